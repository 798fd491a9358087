"""The live node graph of `make demo`, each node a separate process on a private, localhost-only
DDS domain: bag_play -> fusion_node -> bag_record, scored against the bag's ground truth (poses,
or registration events); and transceiver_emulator -> pty -> ranging_driver -> fusion_node."""
from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Iterator

from .bag import bagio
from .evaluation import estimates_from_poses, metrics
from .filter.registration import BOARDED, INSIDE, OUTSIDE, UNKNOWN, Transition
from .plots import sigma_plot, trajectory_plot

BIN = Path(sys.executable).parent
READY_TIMEOUT_S = 60.0  # a node's first start compiles the filter kernels (about 20 s, 2 cores)
OUTPUTS = ("/fused_pose", "/wsn_pose", "/odometry")
REGISTRATION_OUTPUTS = ("/registration/events", "/registration/wsn_events", "/registration/state")
LATE_COUNTS = ("rejected_ranges.stamp_stale", "rejected_detections.stamp_stale", "dropped_late")


def private_ros_env() -> dict[str, str]:
    """Environment for a private graph: own domain id, discovery on this host only."""
    return {**os.environ, "ROS_DOMAIN_ID": str(random.randint(150, 230)),
            "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}


@contextmanager
def process(args: list[str], env: dict[str, str], log: Path) -> Iterator[subprocess.Popen]:
    """A node process logging to `log`; stopped with SIGINT (Ctrl-C) on exit of the block."""
    with log.open("w") as handle:
        proc = subprocess.Popen(args, env=env, stdout=handle, stderr=subprocess.STDOUT, text=True)
        try:
            yield proc
        finally:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                handle.write(f"\n[killed: still running 10 s after SIGINT]\n")


def exe(name: str) -> str:
    """Path of one of the project's console scripts next to this Python."""
    return str(BIN / name)


def wait_for_output(proc: subprocess.Popen, log: Path, text: str,
                    timeout_s: float = READY_TIMEOUT_S) -> None:
    """Block until a process started by `process` has written `text` to its log.

    The readiness signal between processes (a node has matched its peers): no guessed sleeps.
    RuntimeError naming the log if the process ends first or `timeout_s` passes.
    """
    deadline = time.monotonic() + timeout_s
    while text not in log.read_text(errors="replace"):
        if proc.poll() is not None:
            raise RuntimeError(f"{log.name}: the process ended (exit {proc.returncode}) before "
                               f"it printed {text!r}")
        if time.monotonic() > deadline:
            raise RuntimeError(f"{log.name}: no {text!r} within {timeout_s:g} s")
        time.sleep(0.05)


def recorder_ready(recorder: subprocess.Popen, log: Path, topics: tuple[str, ...]) -> None:
    """Wait until bag_record subscribes to each topic (it does once it sees the publisher)."""
    for topic in topics:
        wait_for_output(recorder, log, f"recording {topic} (")


def play_args(bag: Path, rate: float, *extra: str,
              wait_timeout_s: float = READY_TIMEOUT_S) -> list[str]:
    """bag_play that starts only once every played topic has a subscriber (bounded wait)."""
    return [exe("bag_play"), str(bag), "--rate", str(rate), *extra, "--wait-for-subscribers",
            "--wait-timeout", f"{wait_timeout_s:g}", "--delay", "1"]


def play_and_record(bag: Path, params: Path, out: Path, rate: float, recorded: tuple[str, ...],
                    ready: tuple[str, ...], *play_extra: str) -> Path:
    """bag_play (with `play_extra` arguments) -> fusion_node -> bag_record of the `recorded`
    topics, once the recorder has each of `ready`; the recording's path."""
    env, recording = private_ros_env(), out / "recorded"
    with ExitStack() as stack:
        stack.enter_context(process([exe("fusion_node"), "--ros-args", "--params-file", str(params)],
                                    env, out / "fusion_node.log"))
        recorder = stack.enter_context(process(
            [exe("bag_record"), "-o", str(recording), *recorded], env, out / "bag_record.log"))
        recorder_ready(recorder, out / "bag_record.log", ready)
        player = subprocess.run(play_args(bag, rate, *play_extra), env=env, capture_output=True,
                                text=True, timeout=600)
        if player.returncode != 0:
            raise RuntimeError(f"bag_play failed: {player.stderr.strip()}")
        time.sleep(1.0)
    return recording


def play_through_fusion(bag: Path, params: Path, out: Path, rate: float) -> dict:
    """bag_play -> fusion_node -> bag_record; returns message counts and live metrics."""
    return score_recording(play_and_record(bag, params, out, rate,
                                           (*OUTPUTS, "/ground_truth/pose"), OUTPUTS))


def registration_through_fusion(bag: Path, params: Path, out: Path, rate: float
                                ) -> tuple[list[Transition], dict[str, int]]:
    """bag_play -> fusion_node -> bag_record of the registration topics and diagnostics; the
    registered transitions of both filters, as `evaluate` has them, and the node's own counts of
    measurements it refused as late (a machine too slow for the load)."""
    topics = (*REGISTRATION_OUTPUTS, "/diagnostics")
    inputs = [t for t in bagio.topic_types(bag) if not t.endswith("ground_truth/pose")]
    recorded = play_and_record(bag, params, out, rate, topics, topics, "--topics", *inputs)
    return transitions_from_recording(recorded), late_counts(recorded)


def late_counts(recorded: Path) -> dict[str, int]:
    """From the node's last diagnostics: measurements refused as stale or dropped late."""
    last = None
    for message in bagio.read_messages(recorded, ("/diagnostics",)):
        if message.msg.status:
            last = message.msg.status[0]
    values = {kv.key: kv.value for kv in last.values} if last else {}
    return {key: int(values[key]) for key in LATE_COUNTS if key in values}


def transitions_from_recording(recorded: Path) -> list[Transition]:
    """The events (`registration/events`, `registration/wsn_events`) as Transitions, and each
    tag's first determination from `registration/state` where it is `outside` (a state, which
    fusion_node publishes as no event)."""
    events, first = [], {}
    for message in bagio.read_messages(recorded, REGISTRATION_OUTPUTS):
        for status in message.msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if message.topic != "/registration/state":
                events.append(Transition(
                    values["tag_id"], values["filter"], values["event"], values["previous"],
                    INSIDE if values["event"] == BOARDED else OUTSIDE,
                    float(values["crossing_stamp"]), float(values["probability"]),
                    float(values["confirmed_stamp"])))
                continue
            for prefix, name in (("", "fused"), ("wsn_", "wsn")):
                if (values["tag_id"], name) not in first and values[f"{prefix}state"] != UNKNOWN:
                    first[(values["tag_id"], name)] = (values[f"{prefix}state"],
                                                       float(values[f"{prefix}since"]))
    return events + [Transition(tag, name, OUTSIDE, UNKNOWN, OUTSIDE, since, 0.0, since)
                     for (tag, name), (state, since) in first.items() if state == OUTSIDE]


def score_recording(recorded: Path) -> dict:
    """Counts and metrics of a recorded fused_pose / wsn_pose against ground_truth/pose; with
    ground truth, the trajectory and sigma plots go next to the recording."""
    by_topic: dict[str, list] = {}
    for message in bagio.read_messages(recorded):
        by_topic.setdefault(message.topic, []).append(message.msg)
    truth = [(bagio.stamp_seconds(m.header), m.pose.position.x, m.pose.position.y)
             for m in by_topic.get("/ground_truth/pose", [])]
    series = {name: estimates_from_poses(by_topic.get(f"/{name}_pose", []))
              for name in ("wsn", "fused")}
    result = {"counts": {topic: len(msgs) for topic, msgs in sorted(by_topic.items())}}
    result |= {name: metrics(estimates, truth) for name, estimates in series.items()}
    if truth and all(series.values()):
        title = f"{recorded.parent.name}: recorded from fusion_node"
        trajectory_plot(recorded.parent / "trajectory.png", series, truth, title)
        sigma_plot(recorded.parent / "sigma.png", series, title)
    return result


def emulator_through_driver(bag: Path, params: Path, out: Path, range_sigma: float) -> dict:
    """transceiver_emulator (rtb on a pty) -> ranging_driver -> fusion_node; message counts.

    The emulator writes the bag's ranges with a nominal DQF, so the driver ignores the quality
    figure and publishes the simulation's range sigma (m) as variance.
    """
    env, recorded, link = private_ros_env(), out / "recorded", out / "tty_rtb"
    with ExitStack() as stack:
        stack.enter_context(process([exe("fusion_node"), "--ros-args", "--params-file", str(params)],
                                    env, out / "fusion_node.log"))
        recorder = stack.enter_context(process(
            [exe("bag_record"), "-o", str(recorded), "/fused_pose", "/tags/tag_1/ranges"], env,
            out / "bag_record.log"))
        recorder_ready(recorder, out / "bag_record.log", ("/fused_pose",))
        emulator = stack.enter_context(process(
            [exe("transceiver_emulator"), "--dialect", "rtb", "--bag", str(bag), "--link",
             str(link), "--garble", "0.05", "--seed", "1"], env, out / "emulator.log"))
        _wait_for(link)
        stack.enter_context(process([exe("ranging_driver"), "--ros-args", "-p", f"port:={link}",
                                     "-p", "dialect:=rtb", "-p", "use_quality:=false", "-p",
                                     f"range_sigma:={range_sigma}"],
                                    env, out / "ranging_driver.log"))
        emulator.wait(timeout=120)
        time.sleep(1.0)
    return score_recording(recorded)


def _wait_for(path: Path, timeout: float = 10.0) -> None:
    end = time.monotonic() + timeout
    while not path.exists():
        if time.monotonic() > end:
            raise RuntimeError(f"{path} did not appear")
        time.sleep(0.05)
