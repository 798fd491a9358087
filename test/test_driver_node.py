"""End-to-end tests of the ranging_driver node: a real pty, the node spun in-process, subscribers."""
import itertools
import subprocess
import sys
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import MarkerArray

from driver_support import Pty, RangeCollector, make_driver, ros_context, spinning, wait_for, write_frames
from wsn_ranging_driver.config import ConfigError
from wsn_ranging_driver.emulation import frames, garbled, hallway_epochs

FRAMES = 4_000
GARBLE = 0.05
TOPIC = "tags/tag_1/ranges"
BEST, WORST, SIGMA = 0.05, 1.0, 0.1


def _expected_variance(dialect: str, quality: float) -> float:
    if dialect == "dwm1001":
        return SIGMA ** 2
    if dialect == "nlink":  # the RSSI bytes have 0.5 dB steps
        gap_db = round((10.0 - 4.0 * quality) * 2.0) / 2.0
        quality = min(1.0, max(0.0, (10.0 - gap_db) / 4.0))
    return (WORST + (BEST - WORST) * quality) ** 2


def _driver(context, port, dialect, **extra):
    return make_driver(context, port=str(port), dialect=dialect, range_sigma=SIGMA,
                       quality_sigma_best=BEST, quality_sigma_worst=WORST, **extra)


@pytest.mark.parametrize("dialect", ["rtb", "dwm1001", "nlink"])
def test_every_valid_frame_is_published_once_with_frame_range_and_variance(tmp_path, dialect):
    stream = list(garbled(itertools.islice(frames(hallway_epochs(), dialect), FRAMES), dialect, GARBLE, seed=3))
    want = [(f"anchor_{r.anchor_id}", r.range_m, _expected_variance(dialect, r.quality))
            for f in stream for r in f.readings]
    assert sum(1 for f in stream if not f.readings) > FRAMES * GARBLE * 0.4  # garbled frames are really there
    pty = Pty(tmp_path / "tty")
    with ros_context() as context:
        driver = _driver(context, pty.link, dialect)
        collector = RangeCollector(context, TOPIC)
        try:
            with spinning(context, driver, collector):
                assert wait_for(lambda: driver.port_state == "connected", 5.0)
                write_frames(pty, stream, lambda: len(collector.raw))
                wait_for(lambda: len(collector.raw) >= len(want), 20.0)
                time.sleep(0.2)
            messages = collector.messages()
            skipped = driver.skipped()
        finally:
            driver.close()
            pty.close()
    got = [(m.header.frame_id, m.range, m.variance) for m in messages]
    assert len(got) == len(want)
    for (frame_id, range_m, variance), (want_frame, want_range, want_variance) in zip(got, want):
        assert frame_id == want_frame
        assert range_m == pytest.approx(want_range, abs=1e-6)
        assert variance == pytest.approx(want_variance, rel=1e-6)
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in messages]
    assert stamps == sorted(stamps) and stamps[0] > 0
    assert sum(skipped.values()) > 0


def test_dwm1001_anchor_positions_are_latched_on_anchors(tmp_path):
    stream = list(itertools.islice(frames(hallway_epochs(), "dwm1001"), 5))
    pty = Pty(tmp_path / "tty")
    with ros_context() as context:
        driver = _driver(context, pty.link, "dwm1001")
        try:
            with spinning(context, driver):
                assert wait_for(lambda: driver.port_state == "connected", 5.0)
                pty.write(b"".join(f.data for f in stream))
                assert wait_for(lambda: driver.published == 25, 5.0)
            late = RangeCollector(context, "unused")  # a node that subscribes after the fact
            latched = []
            qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
            late.create_subscription(MarkerArray, "anchors", latched.append, qos)
            with spinning(context, driver, late):
                assert wait_for(lambda: latched, 5.0)
        finally:
            driver.close()
            pty.close()
    markers = {m.ns: (m.pose.position.x, m.pose.position.y, m.pose.position.z) for m in latched[-1].markers}
    assert markers == {f"anchor_{r.anchor_id}": r.position for r in stream[0].readings}


def test_port_missing_then_unplugged_and_replugged_driver_resumes(tmp_path):
    link = tmp_path / "tty"
    stream = list(itertools.islice(frames(hallway_epochs(), "rtb"), 200))
    with ros_context() as context:
        driver = _driver(context, link, "rtb", diagnostics_period=0.1)
        collector = RangeCollector(context, TOPIC)
        diagnostics = []
        collector.create_subscription(DiagnosticArray, "diagnostics", diagnostics.append, 10)
        pty = None
        try:
            with spinning(context, driver, collector):
                time.sleep(0.5)
                assert driver.port_state == "disconnected"  # no device yet: the node waits
                pty = Pty(link)
                assert wait_for(lambda: driver.port_state == "connected", 3.0)
                write_frames(pty, stream[:100], lambda: len(collector.raw))
                assert wait_for(lambda: len(collector.raw) == 100, 5.0)
                pty.close()  # unplugged mid-stream
                assert wait_for(lambda: driver.port_state == "disconnected", 3.0)
                pty.open()  # plugged in again, same path
                assert wait_for(lambda: driver.port_state == "connected", 3.0)
                write_frames(pty, stream[100:], lambda: len(collector.raw))
                assert wait_for(lambda: len(collector.raw) == 200, 5.0)
                assert wait_for(lambda: _value(diagnostics[-1], "reconnects") == "1", 3.0)
        finally:
            driver.close()
            if pty is not None:
                pty.close()
    assert [m.range for m in collector.messages()] == pytest.approx([f.readings[0].range_m for f in stream])
    states = [_value(d, "port_state") for d in diagnostics]
    assert "disconnected" in states and states[-1] == "connected"
    assert driver.reconnects == 1


def _value(array: DiagnosticArray, key: str) -> str | None:
    return next((kv.value for kv in array.status[0].values if kv.key == key), None)


@pytest.mark.parametrize("name, value", [("dialect", "nmea"), ("port", "nope://host:1"), ("port", " ")])
def test_bad_parameter_stops_with_one_line_naming_it(name, value):
    done = subprocess.run([sys.executable, "-m", "wsn_ranging_driver.driver_node", "--ros-args", "-p",
                           f"{name}:={value}"], capture_output=True, text=True, timeout=30)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and f"parameter '{name}'" in lines[0] and "Traceback" not in done.stderr


def test_bad_parameter_in_process_raises_config_error_naming_it():
    with ros_context() as context:
        with pytest.raises(ConfigError) as error:
            make_driver(context, dialect="nmea")
    assert error.value.name == "dialect"
