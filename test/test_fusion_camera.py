"""The camera model: Eq. 14 and Eq. 18 are inverses for any pose; Jacobian; lens distortion."""
import dataclasses

import numpy as np
import pytest

from people_detector.detections import Box
from wsn_fusion_ros.filter.camera import CameraModel, camera_info_problem, look_at_orientation
from wsn_fusion_ros.filter.camera_measurement import (PROBLEMS, observe_box, observe_frame,
                                                      prepare_boxes)
from wsn_fusion_ros.overlay import TAG_COLOUR, draw_tag
from wsn_fusion_ros.params import CameraConfig

K = [500.0, 0, 320.0, 0, 510.0, 240.0, 0, 0, 1]


def aligned():
    """The paper's camera: at the hallway end, looking along world y, image plane parallel to x."""
    return CameraModel.from_pose(K, [0] * 5, [1.25, -1.0, 1.4],
                                 look_at_orientation([1.25, -1.0, 1.4], [1.25, 20.0, 1.4]))


def tilted():
    """A ceiling camera pitched down by about 25 degrees and yawed."""
    position = [0.3, -0.5, 2.6]
    return CameraModel.from_pose(K, [-0.2, 0.05, 0.001, -0.002, 0.0], position,
                                 look_at_orientation(position, [1.5, 6.0, 0.0]))


@pytest.mark.parametrize("make", [aligned, tilted])
def test_back_project_inverts_project(make):
    camera = make()
    rng = np.random.default_rng(1)
    for point in rng.uniform([0, 2, 0], [2.5, 18, 2], size=(50, 3)):
        pixel, lam = camera.project(point)
        assert lam > 0
        assert np.allclose(camera.back_project(pixel, lam), point, atol=1e-9)


def test_aligned_camera_maps_x_to_u_and_depth_to_lambda():
    camera = aligned()
    pixel, lam = camera.project([2.25, 9.0, 1.4])
    assert lam == pytest.approx(10.0)
    assert pixel == pytest.approx([320.0 + 500.0 * 1.0 / 10.0, 240.0])
    assert np.allclose(camera.image_plane_direction, [1.0, 0.0])


@pytest.mark.parametrize("make", [aligned, tilted])
def test_projection_jacobian_matches_finite_differences(make):
    camera = make()
    point = np.array([1.0, 7.0, 1.0])
    numeric = np.zeros((2, 3))
    for i in range(3):
        step = np.zeros(3)
        step[i] = 1e-6
        numeric[:, i] = (camera.project(point + step)[0] - camera.project(point - step)[0]) / 2e-6
    assert np.allclose(camera.projection_jacobian(point), numeric, atol=1e-5)


def test_undistort_inverts_distort():
    camera = tilted()
    for pixel in ([10.0, 20.0], [320.0, 240.0], [600.0, 450.0]):
        assert np.allclose(camera.undistort(camera.distort(pixel)), pixel, atol=1e-3)


def test_with_intrinsics_replaces_k_and_d_only():
    camera = aligned().with_intrinsics([400.0, 0, 300, 0, 400, 200, 0, 0, 1], [0.1, 0, 0, 0, 0])
    assert camera.K[0, 0] == 400.0 and camera.D[0] == 0.1
    assert np.allclose(camera.position, [1.25, -1.0, 1.4])


@pytest.mark.parametrize("k, d, model, problem", [
    (K, [0.1, 0.0, 0.0, 0.0, 0.0], "plumb_bob", None),
    (K, [], "", None),
    (K, [0.01] * 8, "rational_polynomial", None),
    (K, [0.1, 0.0, 0.0], "plumb_bob", "unsupported_distortion"),  # OpenCV raises on it
    (K, [0.1, 0.0, 0.0, 0.0], "equidistant", "unsupported_distortion"),  # a fisheye's model
    ([0.0] * 9, [], "", "uncalibrated"),
    (K, [float("nan")] * 5, "plumb_bob", "non_finite"),
])
def test_a_camera_info_is_used_only_if_the_camera_model_can_use_it(k, d, model, problem):
    assert camera_info_problem(k, d, model) == problem
    if problem is None:
        camera = aligned().with_intrinsics(k, d)
        assert np.allclose(camera.undistort(camera.distort([100.0, 80.0])), [100.0, 80.0],
                           atol=1e-3)


def _config(measurement):
    return CameraConfig(min_score=0.3,
                        person_height=1.75, height_ratio_max=2.0, measurement=measurement,
                        sigma_obj=0.2, sigma_pixels=8.0, sigma_tag_offset=0.15,
                        box_centre_height=1.0)


def _box_at(camera, point, score=0.9):
    pixel, lam = camera.project(point)
    height = 510.0 * 1.75 / lam
    return Box(*camera.distort(pixel), 0.4 * height, height, score)


def test_paper_measurement_back_projects_box_to_tag_x():
    camera = aligned()
    x_pred = np.array([1.0, 0.0, 8.0, 0.0])
    box = _box_at(camera, [1.6, 8.0, 1.0])
    observation = observe_box(box, x_pred, camera, _config("paper"), tag_height=1.0)
    assert observation.innovation == pytest.approx([0.6])  # x_obj = 1.6, predicted 1.0
    assert np.array_equal(observation.H, [[1, 0, 0, 0]])
    assert observation.R[0, 0] == pytest.approx(0.04)


def test_image_plane_variance_grows_with_depth():
    camera = tilted()
    near = observe_box(_box_at(camera, [1.0, 3.0, 1.0]), np.array([1.0, 0, 3.0, 0]), camera,
                       _config("image_plane"), 1.0)
    far = observe_box(_box_at(camera, [1.0, 12.0, 1.0]), np.array([1.0, 0, 12.0, 0]), camera,
                      _config("image_plane"), 1.0)
    assert far.R[0, 0] > 2 * near.R[0, 0]
    assert near.innovation == pytest.approx([0.0], abs=1e-6)


def test_pixel_measurement_is_the_box_centre_against_the_projected_body():
    camera = tilted()
    truth = np.array([1.4, 0.0, 7.0, 0.0])
    box = _box_at(camera, [1.4, 7.0, 1.0])
    predicted = np.array([1.1, 0.0, 7.5, 0.0])
    observation = observe_box(box, predicted, camera, _config("pixel"), 1.0)
    assert observation.dof == 2
    # linearised: innovation ~ H (truth - predicted), v included (depth seen by a tilted camera)
    assert np.allclose(observation.innovation, observation.H @ (truth - predicted), rtol=0.1)
    assert abs(observation.innovation[1]) > 5.0
    assert np.all(np.linalg.eigvalsh(observation.R) >= 64.0 - 1e-9)


def test_implausible_boxes_are_refused_with_reason():
    camera = aligned()
    x_pred = np.array([1.0, 0.0, 8.0, 0.0])
    good = _box_at(camera, [1.0, 8.0, 1.0])
    huge = Box(good.u, good.v, good.width * 4, good.height * 4, 0.9)
    assert observe_box(huge, x_pred, camera, _config("paper"), 1.0) == "implausible_size"
    weak = Box(good.u, good.v, good.width, good.height, 0.1)
    assert observe_box(weak, x_pred, camera, _config("paper"), 1.0) == "low_score"
    behind = np.array([1.0, 0.0, -5.0, 0.0])
    assert observe_box(good, behind, camera, _config("paper"), 1.0) == "behind_camera"


@pytest.mark.parametrize("measurement", ["paper", "image_plane", "pixel"])
def test_a_tag_in_the_camera_plane_is_behind_it_and_raises_nothing(measurement):
    """The compiled projection divides by the depth: at depth 0 it gives inf, as numpy does, and
    the box is refused, instead of raising ZeroDivisionError (numba's default) in a node."""
    camera = aligned()
    in_plane = np.array([3.0, 0.0, -1.0, 0.0])  # y of the camera, tag and camera at 1.4 m
    _, lam = camera.project([3.0, -1.0, 1.4])
    assert lam == 0.0 and np.all(np.isinf(camera.project([3.0, -1.0, 1.4])[0]))
    box = _box_at(camera, [1.0, 8.0, 1.0])
    assert observe_box(box, in_plane, camera, _config(measurement), 1.4) == "behind_camera"


@pytest.mark.parametrize("measurement", ["paper", "image_plane", "pixel"])
def test_a_frame_seen_by_several_tags_at_once_is_each_box_seen_by_each_tag(measurement):
    """observe_frame (every tag x every box in array operations) against the one-point camera
    calls, box by box and tag by tag: the batching mixes up no tag and no box."""
    camera, config = tilted(), _config(measurement)
    config = dataclasses.replace(config, box_centre_bias=(-0.04, 0.06))
    rng = np.random.default_rng(7)
    people = rng.uniform([0.0, 3.0, 1.0], [2.5, 12.0, 1.0], size=(6, 3))
    boxes = [_box_at(camera, p) for p in people]
    boxes[2] = Box(boxes[2].u, boxes[2].v, boxes[2].width, boxes[2].height, 0.1)  # low score
    states = np.column_stack([rng.uniform(0.0, 2.5, 5), rng.normal(0, 1, 5),
                              rng.uniform(3.0, 12.0, 5), rng.normal(0, 1, 5)])
    states[3, 2] = -4.0  # behind the camera
    frame = prepare_boxes(boxes, camera, config)
    seen = observe_frame(frame, states, np.zeros((5, 4, 4)), camera, config, 1.0, "cam").each()
    found = {PROBLEMS[p] for observed in seen for p in observed.problems}
    assert found == set(PROBLEMS)  # usable pairs and every reason are exercised
    for x, observed in zip(states, seen):
        lam = camera.project([x[0], x[2], 1.0])[1]
        for i, box in enumerate(boxes):
            problem = PROBLEMS[observed.problems[i]]
            if box.score < 0.3:
                assert problem == "low_score"
                continue
            if lam <= 0:
                assert problem == "behind_camera"
                continue
            ratio = box.height / (camera.focal_length * 1.75 / lam)
            assert (problem == "implausible_size") == (not 0.5 <= ratio <= 2.0)
            if problem:
                continue
            pixel = camera.undistort([box.u + 0.04 * box.height, box.v - 0.06 * box.height])
            if measurement == "pixel":
                body = np.array([x[0], x[2], 1.0])
                expected = pixel - camera.project(body)[0]
                assert np.allclose(observed.H[:, [0, 2]], camera.projection_jacobian(body)[:, :2])
            elif measurement == "paper":
                expected = [camera.back_project(pixel, lam)[0] - x[0]]
            else:
                direction = camera.image_plane_direction
                expected = [direction @ (camera.back_project(pixel, lam)[:2] - x[[0, 2]])]
            assert np.allclose(observed.innovations[i], expected, atol=1e-9)
            single = observe_box(box, x, camera, config, 1.0, "cam")
            assert np.allclose(single.innovation, expected, atol=1e-9)
            assert np.allclose(single.R, observed.R) and single.camera_frame == "cam"


def test_mahalanobis_distances_of_a_frame_are_each_boxes_own_for_each_tag():
    """The batched distances of observe_frame against Eq. 3 and y^T S^-1 y tag by tag, for a 2-dof
    pixel and a 1-dof measurement."""
    camera = tilted()
    boxes = [_box_at(camera, [x, 7.0, 1.0]) for x in (0.5, 1.0, 2.0)]
    states = np.array([[1.0, 0.0, 7.0, 0.0], [1.5, 0.5, 6.0, -0.2]])
    covariances = np.array([np.diag([0.3, 1.0, 0.5, 1.0]),
                            [[0.4, 0.1, 0.05, 0.0], [0.1, 1.0, 0.0, 0.0],
                             [0.05, 0.0, 0.2, 0.1], [0.0, 0.0, 0.1, 1.0]]])
    for measurement in ("pixel", "image_plane"):
        config = _config(measurement)
        seen = observe_frame(prepare_boxes(boxes, camera, config), states, covariances, camera,
                             config, 1.0).each()
        for observed, P in zip(seen, covariances):
            S = observed.H @ P @ observed.H.T + observed.R
            for y, d2 in zip(observed.innovations, observed.distances):
                assert d2 == pytest.approx(y @ np.linalg.solve(S, y), rel=1e-12)
        assert seen[0].distances[0] != pytest.approx(seen[1].distances[0])


def test_the_tag_overlay_draws_a_tag_in_view_and_skips_one_that_projects_far_off_the_frame():
    """A tag just in front of the camera's plane projects to pixels beyond OpenCV's int32: the
    debug image's callback raised on it."""
    camera = aligned()
    frame = draw_tag(np.zeros((480, 640, 3), np.uint8), camera, np.array([1.25, 0, 5.0, 0]), 1.0,
                     "tag_1")
    (u, v), _ = camera.project(np.array([1.25, 5.0, 1.0]))
    assert tuple(frame[int(round(v)), int(round(u))]) == TAG_COLOUR
    beside = draw_tag(np.zeros((480, 640, 3), np.uint8), camera,
                      np.array([2.25, 0, -1.0 + 1e-9, 0]), 1.0, "tag_1")
    assert beside.max() == 0
