"""people_detector executables: --help, one-line errors with exit code 2, detect_video output and scores."""
import io
import json
import signal
import subprocess
import sys
from pathlib import Path

import cv2
import pytest

from people_detector import detect_video
from people_detector.detector import DefaultHogDetector, HogDetector
from people_detector.evaluation import read_mot, score_sequence
from people_detector.video import VideoReader

BIN = Path(sys.executable).parent
ROOT = Path(__file__).parents[1]
FIXTURES = Path(__file__).parent / "fixtures" / "tud_campus"
SHARED_VIDEO = ROOT.parent / "shared" / "data" / "video-tud-campus"


def run(*args, timeout=60):
    return subprocess.run([str(BIN / args[0]), *args[1:]], capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("exe, documented", [("people_detector", "min_person_height_px (default 148.0)"),
                                             ("video_source", "camera_info_file"), ("detect_video", "--gt")])
def test_every_executable_has_help(exe, documented):
    done = run(exe, "--help")
    assert done.returncode == 0 and f"usage: {exe}" in done.stdout and documented in done.stdout


@pytest.mark.parametrize("args, message", [
    (("people_detector", "--ros-args", "-p", "scale_step:=0.5"), "'scale_step'"),
    (("people_detector", "--ros-args", "-p", "win_stride_px:=fast"), "win_stride_px"),
    (("people_detector", "--ros-args", "--params-file", "/no/such.yaml"), "/no/such.yaml"),
    (("people_detector", "--frobnicate"), "--frobnicate"),
    (("video_source", "--ros-args", "-p", "source:=/no/such.mp4"), "'source'"),
    (("detect_video", "/no/such.mp4"), "/no/such.mp4"),
    (("detect_video",), "video"),
])
def test_bad_arguments_end_with_one_line_and_exit_code_2(args, message):
    done = run(*args)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in done.stderr


def test_ros_params_file_is_accepted(tmp_path):
    params = ROOT / "src" / "people_detector" / "config" / "video_source.yaml"
    text = params.read_text().replace('source: "0"', f'source: "{tmp_path / "missing.avi"}"')
    (tmp_path / "params.yaml").write_text(text)
    done = run("video_source", "--ros-args", "--params-file", str(tmp_path / "params.yaml"))
    assert done.returncode == 2 and "missing.avi" in done.stderr  # the file's value was read


def clip(path: Path) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25, (640, 480))
    for frame in sorted(FIXTURES.glob("*.jpg")):
        writer.write(cv2.imread(str(frame)))
    writer.release()
    return path


def renumbered_truth(path: Path) -> Path:
    """The fixture ground truth with frames 1, 24, 71 renumbered 1, 2, 3 (their order in the clip)."""
    order = {1: 1, 24: 2, 71: 3}
    rows = [line.split(",", 1) for line in (FIXTURES / "gt.txt").read_text().splitlines()]
    path.write_text("".join(f"{order[int(f)]},{rest}\n" for f, rest in rows))
    return path


def test_detect_video_writes_mot_rows_and_scores(tmp_path):
    boxes = tmp_path / "boxes.txt"
    done = run("detect_video", str(clip(tmp_path / "clip.avi")), "--gt", str(renumbered_truth(tmp_path / "gt.txt")),
               "--output", str(boxes))
    assert done.returncode == 0, done.stderr
    rows = [line.split(",") for line in boxes.read_text().splitlines()]
    assert rows and all(len(r) == 10 and r[1] == "-1" and r[7:] == ["-1"] * 3 for r in rows)
    assert {r[0] for r in rows} == {"1", "2", "3"}
    metrics = json.loads((tmp_path / "boxes.metrics.json").read_text())
    assert metrics["frames"] == 3 and metrics["f1"] > 0.5 and metrics["fps"] > 0
    assert f"F1 {metrics['f1']:.3f}" in done.stderr


def test_detect_video_reads_settings_from_a_params_file(tmp_path, capsys):
    params = tmp_path / "params.yaml"
    params.write_text("people_detector:\n  ros__parameters:\n    roi_px: [0, 0, 200, 480]\n")
    assert detect_video.main([str(clip(tmp_path / "clip.avi")), "--params", str(params)]) == 0
    rows = [line.split(",") for line in capsys.readouterr().out.splitlines()]
    assert rows and all(float(r[2]) + float(r[4]) / 2 <= 200 for r in rows)  # box centres inside the ROI


def test_detect_video_rejects_a_bad_params_file(tmp_path):
    params = tmp_path / "params.yaml"
    params.write_text("people_detector:\n  ros__parameters:\n    scale_step: 0.5\n")
    done = run("detect_video", str(clip(tmp_path / "clip.avi")), "--params", str(params))
    assert done.returncode == 2 and "'scale_step'" in done.stderr


@pytest.mark.skipif(not SHARED_VIDEO.is_dir(), reason="../shared/data/video-tud-campus not present")
def test_tuned_beats_opencv_defaults_on_the_full_tud_campus_video():
    cv2.setNumThreads(2)
    reader = VideoReader(str(SHARED_VIDEO / "TUD-Campus.mp4"))
    frames = list(reader.frames())
    truth = read_mot(SHARED_VIDEO / "gt" / "gt.txt")
    results = {}
    for name, detector in (("tuned", HogDetector()), ("default", DefaultHogDetector())):
        boxes, busy = detect_video.run(frames, detector, None, io.StringIO())
        results[name] = (score_sequence(boxes, truth).f1, len(frames) / busy)
    assert len(frames) == 71
    assert results["tuned"][0] > results["default"][0] + 0.2
    assert results["tuned"][1] >= 2 * results["default"][1]



@pytest.mark.parametrize("exe, args", [("people_detector", []),
                                       ("video_source", ["-p", "loop:=true", "-p", "rate_hz:=10.0"])])
def test_ctrl_c_exits_cleanly(exe, args, tmp_path):
    params = ["-p", f"source:={clip(tmp_path / 'clip.avi')}"] if exe == "video_source" else []
    proc = subprocess.Popen([str(BIN / exe), "--ros-args", *params, *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    started = proc.stderr.readline()  # the node's first log line says it runs
    proc.send_signal(signal.SIGINT)
    _, rest = proc.communicate(timeout=20)
    assert "[INFO]" in started and proc.returncode == 0 and "Traceback" not in rest


RACE = """
import rclpy
import rclpy.executors
from rclpy.node import Node
from rclpy.task import Future

real_wait_set = rclpy.executors._rclpy.WaitSet


def signalled_wait_set(*args, **kwargs):  # SIGINT lands between the executor's ok() check and
    rclpy.try_shutdown()  # its wait set: rclpy's handler shuts the context down first
    return real_wait_set(*args, **kwargs)


rclpy.executors._rclpy.WaitSet = signalled_wait_set
if "{helper}" == "run_node":
    from people_detector.cli import run_node

    def make_node():
        node = Node("raced")
        node.done = Future()
        return node

    raise SystemExit(run_node("raced", "a node", make_node, {{}}, ["raced"]))
if "{helper}" == "ranging_driver":
    from wsn_ranging_driver.driver_node import main

    raise SystemExit(main(["--ros-args", "-p", "port:=loop://"]))
from wsn_fusion_ros.cli import spin_until_stopped

rclpy.init()
spin_until_stopped(Node("raced"))
"""


@pytest.mark.parametrize("helper", ["run_node", "spin_until_stopped", "ranging_driver"])
def test_a_signal_racing_the_executors_wait_set_still_exits_cleanly(helper):
    """rcl refuses the wait set of a context the signal has just shut down (RCLError, a
    RuntimeError): that is the stop, not a crash (it failed test_ctrl_c_exits_cleanly about once
    in 150 runs on a loaded machine)."""
    done = subprocess.run([sys.executable, "-c", RACE.format(helper=helper)], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0 and "Traceback" not in done.stderr, done.stderr[-2000:]
