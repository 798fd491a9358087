"""Faults survived, with real processes: the detector killed and restarted, the serial port
vanishing and coming back, fusion_node restarted while data flows."""
import time
from contextlib import ExitStack
from pathlib import Path

import numpy as np

from fixtures.vehicle_listener import READY_LINE, listener_output
from wsn_fusion_ros.bag.bag_play import PLAYING_LOG
from wsn_fusion_ros.fusion_node import READY_LOG
from wsn_fusion_ros.graph_demo import exe, play_args, private_ros_env, process, wait_for_output

ROOT = Path(__file__).resolve().parents[1]
BAG, PARAMS = ROOT / "bags" / "hallway_away", ROOT / "bags" / "hallway_away.yaml"
FIXTURES = Path(__file__).parent / "fixtures"
STATUS = "fusion_node: tag_1"
FUSION_INPUTS = ("/tags/tag_1/ranges", "/camera/detections", "/camera/camera_info")
DOWN_S = 3.0  # how long each faulty part stays away


def fusion_args(*extra: str) -> list[str]:
    return [exe("fusion_node"), "--ros-args", "--params-file", str(PARAMS), "-p",
            "diagnostics_period:=0.2", *extra]


def listen(stack: ExitStack, env: dict, out: Path):
    listener = stack.enter_context(process(
        [exe("python"), str(FIXTURES / "vehicle_listener.py"), str(out / "received.json")], env,
        out / "listener.log"))
    wait_for_output(listener, out / "listener.log", READY_LINE)


def poses_between(received: dict, start: float, end: float) -> np.ndarray:
    """Fused poses (stamp, x, y, var_x, var_y) that arrived between two monotonic times."""
    rows = np.asarray(received["fused_pose"], dtype=float)
    arrivals = np.asarray(received["fused_arrivals"])
    return rows[(arrivals >= start) & (arrivals < end)]


def test_detector_killed_and_restarted_fusion_goes_on_and_the_camera_comes_back(tmp_path):
    env, follower_args = private_ros_env(), [exe("python"), str(FIXTURES / "detections_follower.py"),
                                             str(BAG)]
    with ExitStack() as stack:
        fusion = stack.enter_context(process(fusion_args(), env, tmp_path / "fusion.log"))
        wait_for_output(fusion, tmp_path / "fusion.log", READY_LOG)
        listen(stack, env, tmp_path)
        detector = stack.enter_context(process(follower_args, env, tmp_path / "detector1.log"))
        wait_for_output(detector, tmp_path / "detector1.log", "READY")
        player = stack.enter_context(process(play_args(BAG, 1, "--topics", "/tags/tag_1/ranges",
                                                       "/camera/camera_info"), env,
                                             tmp_path / "play.log"))
        wait_for_output(player, tmp_path / "play.log", f"{PLAYING_LOG} ")
        time.sleep(5.0)
        detector.kill()
        killed = time.monotonic()
        time.sleep(DOWN_S)
        restarted = time.monotonic()
        again = stack.enter_context(process(follower_args, env, tmp_path / "detector2.log"))
        wait_for_output(again, tmp_path / "detector2.log", "READY")
        assert player.wait(60) == 0
        ended = time.monotonic()  # the bag's last range: after it the output is predict-only
    received = listener_output(tmp_path)
    before, down = poses_between(received, 0, killed), poses_between(received, killed + 1.0, restarted)
    # up to the last range, not the shutdown's tail: on a loaded machine (CI) the processes took
    # seconds to stop, predict-only poses kept coming and sigma x grew to 15 m among them
    after = poses_between(received, restarted + 2.0, ended)
    assert len(down) > 20 * (DOWN_S - 1.0)  # ranges keep coming: a fused pose for each
    assert len(after) > 50
    # sigma x across the hallway grows without the camera and drops again once it is back
    assert np.mean(down[:, 3]) > 2.0 * max(np.mean(before[-30:, 3]), np.mean(after[:, 3]))


def test_serial_port_vanishes_and_comes_back(tmp_path):
    env, link = private_ros_env(), tmp_path / "tty"
    emulator_args = [exe("transceiver_emulator"), "--dialect", "rtb", "--bag", str(BAG),
                     "--link", str(link)]
    with ExitStack() as stack:
        fusion = stack.enter_context(process(fusion_args("-p", "camera.enabled:=false"), env,
                                             tmp_path / "fusion.log"))
        wait_for_output(fusion, tmp_path / "fusion.log", READY_LOG)
        listen(stack, env, tmp_path)
        emulator = stack.enter_context(process(emulator_args, env, tmp_path / "emulator1.log"))
        wait_for_output(emulator, tmp_path / "emulator1.log", "/dev/pts/")
        stack.enter_context(process([exe("ranging_driver"), "--ros-args", "-p", f"port:={link}",
                                     "-p", "dialect:=rtb", "-p", "use_quality:=false", "-p",
                                     "range_sigma:=0.45"], env, tmp_path / "driver.log"))
        time.sleep(5.0)
        emulator.kill()  # the transceiver unplugged: its pseudo-terminal is gone
        unplugged = time.monotonic()
        time.sleep(DOWN_S)
        replugged = time.monotonic()
        again = stack.enter_context(process(emulator_args, env, tmp_path / "emulator2.log"))
        again.wait(30)
        time.sleep(0.5)
    received = listener_output(tmp_path)
    levels = [(t, level, message) for t, name, level, message in received["diagnostic_levels"]
              if name == STATUS]
    warned = [t for t, level, message in levels
              if level == 1 and "predict only" in message and unplugged < t < replugged]
    assert warned  # WARN while the port is away
    assert any(t > replugged and level == 0 for t, level, _ in levels)  # and OK once it is back
    assert len(poses_between(received, unplugged + 1.5, replugged)) >= 5  # predict-only output
    after = poses_between(received, replugged + 2.0, np.inf)
    assert len(after) > 100, (  # tracking again; else say what the node refused (once flaky)
        f"{len(after)} poses after the replug; fusion_node: "
        f"{received['diagnostics'].get('fusion_node: tag_1')}; "
        f"driver: {[v for k, v in received['diagnostics'].items() if 'ranging_driver' in k]}")


def test_fusion_node_restarted_while_data_flows(tmp_path):
    env = private_ros_env()
    with ExitStack() as stack:
        first = stack.enter_context(process(fusion_args(), env, tmp_path / "fusion1.log"))
        wait_for_output(first, tmp_path / "fusion1.log", READY_LOG)
        listen(stack, env, tmp_path)
        player = stack.enter_context(process(play_args(BAG, 1, "--topics", *FUSION_INPUTS), env,
                                             tmp_path / "play.log"))
        wait_for_output(player, tmp_path / "play.log", f"{PLAYING_LOG} ")
        time.sleep(5.0)
        first.kill()
        killed = time.monotonic()
        second = stack.enter_context(process(fusion_args(), env, tmp_path / "fusion2.log"))
        wait_for_output(second, tmp_path / "fusion2.log", READY_LOG)
        back = time.monotonic()
        assert player.wait(60) == 0
    received = listener_output(tmp_path)
    assert len(poses_between(received, 0, killed)) > 50
    after = poses_between(received, back + 1.0, np.inf)
    assert len(after) > 100
    assert np.isfinite(after).all()
    assert (np.diff(after[:, 0]) >= 0).all()  # the new node's poses in stamp order
