"""The fusion params YAML: ROS layout, schema checks, one-line errors naming the parameter."""
import math

import pytest
import yaml

from wsn_fusion_ros.params import ParamError, build_config, load_params_file

ANCHORS = {"a1": [0.0, 0.0, 2.0], "a2": [2.5, 5.0, 2.0], "a3": [0.0, 10.0, 2.0]}
CAMERA = {"position": [1.0, -1.0, 1.4], "orientation": [0.5, -0.5, 0.5, -0.5]}


def write(tmp_path, parameters, key="fusion_node"):
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump({key: {"ros__parameters": parameters}}))
    return path


@pytest.mark.parametrize("key", ["fusion_node", "/fusion_node", "/**", "/robot/fusion_node"])
def test_node_name_or_wildcard_section_is_read(tmp_path, key):
    flat = load_params_file(write(tmp_path, {"anchors": ANCHORS, "camera": CAMERA}, key))
    config = build_config(flat)
    assert config.anchors["a2"] == (2.5, 5.0, 2.0)
    assert config.cameras[0].position == (1.0, -1.0, 1.4)


def test_node_section_overrides_wildcard(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump({
        "/**": {"ros__parameters": {"anchors": ANCHORS, "mode": "paper", "camera": CAMERA}},
        "fusion_node": {"ros__parameters": {"mode": "sequential"}}}))
    assert build_config(load_params_file(path)).mode == "sequential"


@pytest.mark.parametrize("parameters, name", [
    ({"anchors": ANCHORS, "camera": CAMERA, "tag_hieght": 1.0}, "tag_hieght"),
    ({"anchors": ANCHORS, "camera": CAMERA, "mode": "fast"}, "mode"),
    ({"anchors": ANCHORS, "camera": CAMERA, "window_size": 0}, "window_size"),
    ({"anchors": ANCHORS, "camera": CAMERA, "process_noise_q": math.nan}, "process_noise_q"),
    ({"anchors": ANCHORS, "camera": CAMERA, "range_sigma": "0.3"}, "range_sigma"),
    ({"anchors": {"a1": [0, 0]}, "camera": CAMERA}, "anchors.a1"),
    ({"anchors": {"a1": [0, 0, 1]}, "camera": CAMERA}, "anchors"),
    ({"anchors": ANCHORS, "camera": {**CAMERA, "orientation": [0, 0, 0, 2]}}, "camera.orientation"),
    ({"anchors": ANCHORS, "camera": {"position": [0, 0, 1]}}, "camera.orientation"),
    ({"anchors": ANCHORS, "camera": {**CAMERA, "position": [0, 0]}}, "camera.position"),
    ({"anchors": ANCHORS, "camera": CAMERA, "tag_ids": []}, "tag_ids"),
    ({"anchors": ANCHORS, "camera": {**CAMERA, "track_unbound_frames": 0}},
     "camera.track_unbound_frames"),
    ({"anchors": ANCHORS, "camera": {**CAMERA, "distortion": [-0.05, 0.01, 0.0]}},
     "camera.distortion"),  # OpenCV would raise at the first box
    ({"anchors": ANCHORS, "camera": {**CAMERA, "intrinsics": [0.0, 0.0, 320.0, 240.0]}},
     "camera.intrinsics"),  # a singular K: back-projection would raise
    ({"anchors": ANCHORS, "camera": CAMERA, "tag_ids": ["tag 1"]}, "tag_ids"),  # no topic name
    ({"anchors": ANCHORS, "camera": CAMERA, "tag_ids": ["tag_1", "tag_1"]}, "tag_ids"),
    ({"anchors": ANCHORS, "camera": CAMERA,
      "cameras": {"far-end": {"position": [0, 20, 1], "orientation": [0, 0, 0, 1]}}},
     "cameras.far-end"),
])
def test_bad_parameter_is_named(tmp_path, parameters, name):
    with pytest.raises(ParamError) as error:
        build_config(load_params_file(write(tmp_path, parameters)))
    assert str(error.value).startswith(name + ":")
    assert "\n" not in str(error.value)


def test_missing_section_and_broken_yaml_are_errors(tmp_path):
    with pytest.raises(ParamError, match="no section for 'fusion_node'"):
        load_params_file(write(tmp_path, {"anchors": ANCHORS}, key="other_node"))
    broken = tmp_path / "broken.yaml"
    broken.write_text("fusion_node: [unclosed")
    with pytest.raises(ParamError, match="broken.yaml"):
        load_params_file(broken)
    with pytest.raises(ParamError, match="missing.yaml"):
        load_params_file(tmp_path / "missing.yaml")


def test_ranges_only_config_needs_no_camera(tmp_path):
    config = build_config(load_params_file(write(tmp_path, {"anchors": ANCHORS})),
                          require_camera=False)
    assert config.camera is None
    disabled = build_config({"anchors.a1": [0, 0, 1], "anchors.a2": [1, 0, 1],
                             "anchors.a3": [0, 1, 1], "camera.enabled": False})
    assert disabled.camera is None


def test_further_cameras_take_their_pose_and_share_the_measurement_settings(tmp_path):
    far = {"position": [1.0, 21.0, 1.4], "orientation": [0.0, 0.7071068, -0.7071068, 0.0]}
    config = build_config(load_params_file(write(tmp_path, {
        "anchors": ANCHORS, "camera": {**CAMERA, "intrinsics": [400, 400, 320, 240]},
        "cameras": {"far": far}})))
    main, second = config.cameras
    assert (main.name, main.frame_id) == ("camera", "camera_optical")
    assert (second.name, second.frame_id, second.position) == ("far", "far_optical",
                                                               (1.0, 21.0, 1.4))
    assert second.intrinsics == (400, 400, 320, 240)  # fallback taken from camera.*
    for bad, name in (({"far": {"position": [0, 0, 1]}}, "cameras.far.orientation"),
                      ({"far": {**far, "sigma_obj": 1.0}}, "cameras.far.sigma_obj"),
                      ({"far": {**far, "frame_id": "camera_optical"}}, "cameras")):
        with pytest.raises(ParamError) as error:
            build_config(load_params_file(write(tmp_path, {"anchors": ANCHORS, "camera": CAMERA,
                                                           "cameras": bad})))
        assert str(error.value).startswith(name + ":")
