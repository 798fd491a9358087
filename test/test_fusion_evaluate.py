"""`simulate` and `evaluate` end to end: the paper's finding on the bundled hallway bags, outputs,
and one-line errors for bags and params that do not fit."""
import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from wsn_fusion_ros.bag import bagio
from wsn_fusion_ros.sim.simulate import header
from wsn_fusion_ros.evaluate import evaluate
from wsn_fusion_ros.evaluation import CSV_HEADER, load_bag

ROOT = Path(__file__).resolve().parents[1]
BAGS = ("hallway_away", "hallway_towards")


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("evaluate")
    return {(bag, mode): evaluate(ROOT / "bags" / bag, ROOT / "bags" / f"{bag}.yaml",
                                  out / f"{bag}-{mode}", mode) | {"dir": out / f"{bag}-{mode}"}
            for bag in BAGS for mode in ("paper", "sequential")}


@pytest.mark.parametrize("bag", BAGS)
def test_paper_mode_reproduces_the_papers_finding(results, bag):
    fused, wsn = results[bag, "paper"]["fused"], results[bag, "paper"]["wsn"]
    assert fused["rmse_x"] <= 0.5 * wsn["rmse_x"]
    assert 0.9 * wsn["rmse_y"] <= fused["rmse_y"] <= 1.1 * wsn["rmse_y"]
    assert fused["sigma_x_mean"] <= 0.6 * wsn["sigma_x_mean"]


@pytest.mark.parametrize("bag", BAGS)
def test_sequential_mode_beats_paper_mode_with_honest_covariance(results, bag):
    sequential, paper = results[bag, "sequential"], results[bag, "paper"]
    assert sequential["fused"]["rmse_2d"] < paper["fused"]["rmse_2d"]
    for name in ("fused", "wsn"):
        assert 1.0 <= sequential[name]["nees_mean"] <= 4.0  # within a factor 2 of 2 dof
    assert sequential["counts"]["rejected_ranges"] > 0  # the multipath outliers were gated


def test_outputs_are_written_with_bag_time(results):
    result = results["hallway_away", "sequential"]
    folder = result["dir"]
    for name in ("estimates_fused.csv", "estimates_wsn.csv", "metrics.json", "trajectory.png",
                 "sigma.png"):
        assert (folder / name).stat().st_size > 0
    rows = list(csv.reader((folder / "estimates_fused.csv").open()))
    assert tuple(rows[0]) == CSV_HEADER
    assert float(rows[1][0]) > 1.6e9  # absolute ROS time, not relative to the bag start
    stamps = [float(r[0]) for r in rows[1:]]
    assert stamps == sorted(stamps)
    assert len(rows) - 1 == result["fused"]["updates"]
    metrics = json.loads((folder / "metrics.json").read_text())
    assert set(metrics["fused"]) >= {"rmse_x", "rmse_y", "rmse_2d", "sigma_x_mean", "sigma_y_mean",
                                     "nees_mean"}
    assert set(metrics["counts"]) >= {"ranges", "detections", "camera_updates", "rejected_ranges",
                                      "rejected_detections"}
    assert metrics["counts"]["camera_updates"] > 100


def _bag_without(source: Path, target: Path, dropped: set[str]) -> None:
    with bagio.BagWriter(target) as out:
        for topic, msgtype in bagio.topic_types(source).items():
            if topic not in dropped:
                out.add_topic(topic, msgtype)
        for message in bagio.read_messages(source):
            if message.topic not in dropped:
                out.write(message.topic, message.msg, message.log_time_ns)


def test_bag_without_ground_truth_gives_null_metrics(tmp_path):
    bag = tmp_path / "no_truth"
    _bag_without(ROOT / "bags" / "hallway_away", bag, {"/ground_truth/pose"})
    result = evaluate(bag, ROOT / "bags" / "hallway_away.yaml", tmp_path / "out")
    assert result["fused"]["rmse_x"] is None and result["fused"]["nees_mean"] is None
    assert result["fused"]["sigma_x_mean"] > 0
    assert (tmp_path / "out" / "estimates_fused.csv").exists()


def test_ranges_only_bag_runs_without_camera_settings(tmp_path):
    bag = tmp_path / "ranges_only"
    _bag_without(ROOT / "bags" / "hallway_away", bag,
                 {"/camera/detections", "/camera/camera_info"})
    params = yaml.safe_load((ROOT / "bags" / "hallway_away.yaml").read_text())
    del params["fusion_node"]["ros__parameters"]["camera"]
    (tmp_path / "p.yaml").write_text(yaml.safe_dump(params))
    result = evaluate(bag, tmp_path / "p.yaml", tmp_path / "out")
    assert result["fused"] == result["wsn"]


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True)


def test_cli_errors_are_one_line_exit_2(tmp_path):
    empty = tmp_path / "empty"
    _bag_without(ROOT / "bags" / "hallway_away", empty, {"/tags/tag_1/ranges"})
    wrong = yaml.safe_load((ROOT / "bags" / "hallway_away.yaml").read_text())
    wrong["fusion_node"]["ros__parameters"]["anchors"].pop("anchor_3")
    (tmp_path / "wrong.yaml").write_text(yaml.safe_dump(wrong))
    (tmp_path / "garbage").mkdir()
    (tmp_path / "garbage" / "x.mcap").write_bytes(b"not a bag")
    params = str(ROOT / "bags" / "hallway_away.yaml")
    cases = [
        ([str(empty), "--params-file", params], "no sensor_msgs/Range"),
        ([str(ROOT / "bags" / "hallway_away"), "--params-file", str(tmp_path / "wrong.yaml")],
         "anchor_3"),
        ([str(tmp_path / "garbage"), "--params-file", params], "garbage"),
        ([str(tmp_path / "nothing"), "--params-file", params], "nothing"),
    ]
    for args, needle in cases:
        done = run_cli("wsn_fusion_ros.evaluate", *args, "--output-dir", str(tmp_path / "o"))
        assert done.returncode == 2, done.stderr
        assert needle in done.stderr
        assert len(done.stderr.strip().splitlines()) == 1, done.stderr


def test_a_bags_first_usable_camera_info_gives_the_intrinsics(tmp_path):
    """As fusion_node takes them: a CameraInfo without a calibration (K = 0) or with a
    distortion OpenCV's model cannot take (it raised at the first box) is passed over."""
    T = bagio.TYPESTORE.types
    K = [400.0, 0.0, 320.0, 0.0, 400.0, 240.0, 0.0, 0.0, 1.0]

    def info(stamp, k, d):
        roi = T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                    do_rectify=False)
        return T["sensor_msgs/msg/CameraInfo"](
            header=header(stamp, "camera_optical"), height=480, width=640,
            distortion_model="plumb_bob", d=np.array(d, dtype=float), k=np.array(k, dtype=float),
            r=np.eye(3).ravel(), p=np.zeros(12), binning_x=0, binning_y=0, roi=roi)

    with bagio.BagWriter(tmp_path / "bag") as bag:
        bag.add_topic("/camera/camera_info", "sensor_msgs/msg/CameraInfo", bagio.SENSOR_DATA)
        infos = ((1.0, [0.0] * 9, []), (2.0, K, [0.1, 0.0, 0.0]),
                 (3.0, K, [0.1, 0.0, 0.0, 0.0, 0.0]), (4.0, K, [0.2, 0.0, 0.0, 0.0, 0.0]))
        for stamp, k, d in infos:
            bag.write("/camera/camera_info", info(stamp, k, d), int(stamp * 1e9))
    assert load_bag(tmp_path / "bag", []).camera_infos == {
        "camera_optical": (K, [0.1, 0.0, 0.0, 0.0, 0.0])}


def test_simulate_is_seeded_and_writes_the_contract_topics(tmp_path):
    for name in ("a", "b"):
        done = run_cli("wsn_fusion_ros.sim.simulate", "--scenario", "hallway_towards", "--seed", "5",
                       "--output", str(tmp_path / name))
        assert done.returncode == 0, done.stderr
    messages = {n: [(m.topic, m.log_time_ns, bagio.TYPESTORE.serialize_cdr(m.msg, m.msgtype).tobytes())
                    for m in bagio.read_messages(tmp_path / n)] for n in ("a", "b")}
    assert messages["a"] == messages["b"]
    assert bagio.topic_types(tmp_path / "a") == {
        "/tags/tag_1/ranges": "sensor_msgs/msg/Range",
        "/camera/detections": "sensor_msgs/msg/PointCloud2",
        "/camera/camera_info": "sensor_msgs/msg/CameraInfo",
        "/ground_truth/pose": "geometry_msgs/msg/PoseStamped",
    }
    params = yaml.safe_load((tmp_path / "a.yaml").read_text())
    assert set(params["fusion_node"]["ros__parameters"]["anchors"]) == {
        f"anchor_{i}" for i in range(1, 6)}


def test_a_frame_whose_appearance_field_does_not_fit_keeps_its_boxes_offline():
    from std_msgs.msg import Header

    from people_detector import detections
    from people_detector.descriptor import LENGTH
    from wsn_fusion_ros.evaluation import BagData, _add_frame

    box = detections.Box(100.0, 120.0, 20.0, 50.0)
    cloud = detections.encode([box], Header(frame_id="camera_optical"), detections.rclpy_types(),
                              np.zeros((1, LENGTH), np.float32))
    cloud.fields[-1].count = LENGTH + 1  # longer than the point
    data = BagData()
    assert _add_frame(data, cloud)
    assert data.frames[0][1] == [box] and data.frames[0][3] is None
    assert data.counts["rejected_detections.invalid_appearance"] == 1
    assert data.malformed_detections == 0
