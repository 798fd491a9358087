"""A faulty or hostile publisher on fusion_node's topics while a bag plays (real processes)."""
import json
import math
from contextlib import ExitStack
from pathlib import Path

import numpy as np
import pytest

from fixtures.vehicle_listener import READY_LINE, listener_output
from wsn_fusion_ros.evaluation import load_bag, truth_at
from wsn_fusion_ros.graph_demo import exe, play_args, private_ros_env, process, wait_for_output

ROOT = Path(__file__).resolve().parents[1]
BAG, PARAMS = ROOT / "bags" / "hallway_towards", ROOT / "bags" / "hallway_towards.yaml"
FIXTURES = Path(__file__).parent / "fixtures"
FUSION_INPUTS = ("/tags/tag_1/ranges", "/camera/detections", "/camera/camera_info")
HOSTILE_RATE_HZ = 10.0


def run_graph(out: Path, hostile: bool) -> tuple[dict, dict | None]:
    """bag_play -> fusion_node -> listener, with or without the hostile publisher beside."""
    out.mkdir()
    env = private_ros_env()
    with ExitStack() as stack:
        stack.enter_context(process([exe("fusion_node"), "--ros-args", "--params-file",
                                     str(PARAMS), "-p", "sensor_timeout:=30.0",
                                     "-p", "diagnostics_period:=0.2"], env, out / "fusion.log"))
        listener = stack.enter_context(process(
            [exe("python"), str(FIXTURES / "vehicle_listener.py"), str(out / "received.json")],
            env, out / "listener.log"))
        wait_for_output(listener, out / "listener.log", READY_LINE)
        if hostile:
            stack.enter_context(process([exe("python"), str(FIXTURES / "hostile_publisher.py"),
                                         str(HOSTILE_RATE_HZ)], env, out / "hostile.log"))
        player = stack.enter_context(process(play_args(BAG, 1, "--topics", *FUSION_INPUTS), env,
                                             out / "play.log"))
        assert player.wait(120) == 0, (out / "play.log").read_text()
    sent = json.loads((out / "hostile.log").read_text().splitlines()[-1]) if hostile else None
    return listener_output(out), sent


def rmse_2d(poses) -> float:
    rows = np.asarray(poses, dtype=float)
    reference = truth_at(load_bag(BAG, ["tag_1"]).truth["tag_1"], rows[:, 0])
    valid = ~np.isnan(reference[:, 0])
    return float(np.sqrt(np.mean(np.sum((rows[valid, 1:3] - reference[valid]) ** 2, axis=1))))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("hostile")
    return run_graph(base / "clean", False)[0], run_graph(base / "hostile", True)


def test_hostile_publisher_neither_stops_nor_bends_the_fused_output(runs):
    clean, (attacked, sent) = runs
    assert sent["ranges"] >= 80  # 10 messages/s per topic over the 14 s bag
    assert len(attacked["fused_pose"]) >= 0.95 * len(clean["fused_pose"])
    assert rmse_2d(attacked["fused_pose"]) <= 1.1 * rmse_2d(clean["fused_pose"])
    stamps = [row[0] for row in attacked["fused_pose"]]
    data = [m.stamp for m in load_bag(BAG, ["tag_1"]).ranges["tag_1"]]
    assert all(math.isfinite(v) for row in attacked["fused_pose"] for v in row)
    assert min(data) - 1.0 <= min(stamps) and max(stamps) <= max(data) + 1.0


def test_every_hostile_message_is_counted_by_reason(runs):
    _, (attacked, sent) = runs
    counts = {k: int(v) for k, v in attacked["diagnostics"]["fusion_node: tag_1"].items()
              if k.startswith(("rejected", "dropped")) and v.isdigit()}
    ranges = sum(v for k, v in counts.items() if k.startswith(("rejected_ranges", "dropped")))
    assert counts["rejected_ranges.stamp_future"] > 0 and counts["rejected_ranges.stamp_stale"] > 0
    assert counts["rejected_ranges.invalid"] > 0 and counts["rejected_ranges.out_of_limits"] > 0
    assert ranges >= 0.9 * sent["ranges"]  # the last ones may be in flight at the end
    assert counts["rejected_detections.malformed"] > 0
    assert counts["rejected_detections.invalid_box"] > 0
    assert counts["rejected_detections.invalid_appearance"] > 0  # the boxes used without looks
    assert counts["rejected_detections.stamp_future"] > 0
    assert counts["rejected_camera_info.non_finite"] > 0
    assert counts["rejected_camera_info.uncalibrated"] > 0
    assert counts["rejected_camera_info.unsupported_distortion"] > 0
    assert "time_jump_resets" not in attacked["diagnostics"]["fusion_node: tag_1"]  # none
