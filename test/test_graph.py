"""The node graph across processes: bag_play -> fusion_node -> another program on the vehicle."""
import time
from contextlib import ExitStack
from pathlib import Path

import numpy as np
import pytest

from wsn_fusion_ros.evaluate import evaluate
from wsn_fusion_ros.evaluation import load_bag, truth_at
from fixtures.vehicle_listener import READY_LINE, listener_output
from wsn_fusion_ros.graph_demo import exe, play_args, private_ros_env, process, wait_for_output

ROOT = Path(__file__).resolve().parents[1]
BAG, PARAMS = ROOT / "bags" / "hallway_towards", ROOT / "bags" / "hallway_towards.yaml"
LISTENER = Path(__file__).parent / "fixtures" / "vehicle_listener.py"
FUSION_INPUTS = ("/tags/tag_1/ranges", "/camera/detections", "/camera/camera_info")


def rmse_2d(rows, truth):
    rows = np.asarray(rows, dtype=float)
    reference = truth_at(truth, rows[:, 0])
    valid = ~np.isnan(reference[:, 0])
    return float(np.sqrt(np.mean(np.sum((rows[valid, 1:3] - reference[valid]) ** 2, axis=1))))


@pytest.fixture(scope="module")
def received(tmp_path_factory):
    out = tmp_path_factory.mktemp("graph")
    env = private_ros_env()
    with ExitStack() as stack:
        stack.enter_context(process([exe("fusion_node"), "--ros-args", "--params-file",
                                     str(PARAMS), "-p", "sensor_timeout:=30.0"], env,
                                    out / "fusion.log"))
        listener = stack.enter_context(process(
            [exe("python"), str(LISTENER), str(out / "received.json")], env, out / "listener.log"))
        wait_for_output(listener, out / "listener.log", READY_LINE)
        player = stack.enter_context(process(play_args(BAG, 3, "--topics", *FUSION_INPUTS), env,
                                             out / "play.log"))
        assert player.wait(90) == 0, (out / "play.log").read_text()
        time.sleep(1.0)
    return listener_output(out), out


def test_other_vehicle_software_receives_fused_pose_and_odometry(received):
    data, _ = received
    assert len(data["fused_pose"]) > 500
    assert len(data["odometry"]) == len(data["fused_pose"])
    assert {row[2] for row in data["odometry"]} == {"tag_1"}
    assert np.median([row[1] for row in data["odometry"]]) < -0.5  # walking towards the camera
    assert all(row[3] > 0 and row[4] > 0 for row in data["fused_pose"])


def test_live_graph_matches_evaluate_on_the_same_bag(received, tmp_path):
    data, _ = received
    offline = evaluate(BAG, PARAMS, tmp_path, "sequential")["fused"]["rmse_2d"]
    live = rmse_2d(data["fused_pose"], load_bag(BAG, ["tag_1"]).truth["tag_1"])
    assert abs(live - offline) <= 0.01 * offline
