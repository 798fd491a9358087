"""Tests of transceiver_emulator (bag and pattern sources, pty output), the executables' command
lines, the default params file and the quality -> variance mapping."""
import os
import select
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

import wsn_ranging_driver
from wsn_ranging_driver.config import PARAMETERS, ConfigError, coerce, validate
from wsn_ranging_driver.dwm1001 import Dwm1001Parser
from wsn_ranging_driver.nlink import NlinkParser
from wsn_ranging_driver.rtb import RtbParser

PACKAGE_ROOT = Path(wsn_ranging_driver.__file__).resolve().parent.parent
PARSERS = {"rtb": RtbParser, "dwm1001": Dwm1001Parser, "nlink": NlinkParser}
BAG_RANGES = [(0, "anchor_1", 3.25), (0, "anchor_2", 4.5), (1, "anchor_1", 3.3), (1, "anchor_3", 7.75)]


def _write_bag(path: Path) -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    Range, Header, Time = (store.types[t] for t in ("sensor_msgs/msg/Range", "std_msgs/msg/Header",
                                                    "builtin_interfaces/msg/Time"))
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection("/tags/tag_2/ranges", Range.__msgtype__, typestore=store)
        for step, frame_id, range_m in BAG_RANGES:
            stamp = Time(sec=100 + step, nanosec=0)
            msg = Range(header=Header(stamp=stamp, frame_id=frame_id), radiation_type=0, field_of_view=0.0,
                        min_range=0.0, max_range=50.0, range=range_m, variance=0.01)
            writer.write(connection, (100 + step) * 10**9, store.serialize_cdr(msg, Range.__msgtype__))


def _read_pty(process: subprocess.Popen, dialect: str, want: int) -> list:
    path = process.stdout.readline().strip()
    fd = os.open(path, os.O_RDONLY | os.O_NOCTTY)
    parser, out = PARSERS[dialect](), []
    try:
        while len(out) < want and select.select([fd], [], [], 10.0)[0]:
            data = os.read(fd, 4096)
            if not data:  # the emulator closed the pty
                break
            out += parser.feed(data, 0)
    finally:
        os.close(fd)
    return out


@pytest.mark.parametrize("dialect", ["rtb", "dwm1001", "nlink"])
def test_emulator_plays_a_bags_ranges_on_a_pty(tmp_path, dialect):
    _write_bag(tmp_path / "bag")
    process = subprocess.Popen([sys.executable, "-m", "wsn_ranging_driver.emulator", "--dialect", dialect,
                                "--bag", str(tmp_path / "bag"), "--rate", "200"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        out = _read_pty(process, dialect, len(BAG_RANGES))
    finally:
        process.wait(timeout=10)
    assert [(m.anchor_id, m.range_m) for m in out] == [(a.removeprefix("anchor_"), r) for _, a, r in BAG_RANGES]
    assert all(m.tag_id == (None if dialect == "dwm1001" else "2") for m in out)
    assert process.returncode == 0


def test_emulator_pattern_with_garbling_keeps_most_frames(tmp_path):
    process = subprocess.Popen([sys.executable, "-m", "wsn_ranging_driver.emulator", "--dialect", "nlink",
                                "--rate", "0", "--count", "200", "--garble", "0.2"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        out = _read_pty(process, "nlink", 1000)
    finally:
        process.wait(timeout=10)
    assert 500 <= len(out) < 1000  # 200 frames x 5 anchors, about a fifth garbled


@pytest.mark.parametrize("argv", [["--garble", "2"], ["--dialect", "nmea"], ["--bag", "/no/such/bag"]])
def test_emulator_bad_arguments_exit_2(argv):
    done = subprocess.run([sys.executable, "-m", "wsn_ranging_driver.emulator", *argv],
                          capture_output=True, text=True, timeout=30)
    assert done.returncode == 2 and "Traceback" not in done.stderr and "error" in done.stderr


def test_emulator_reads_defaults_from_a_params_file(tmp_path):
    params = tmp_path / "emu.yaml"
    params.write_text(yaml.safe_dump({"transceiver_emulator": {"ros__parameters": {"garble": 7.0}}}))
    done = subprocess.run([sys.executable, "-m", "wsn_ranging_driver.emulator", "--ros-args", "--params-file",
                           str(params)], capture_output=True, text=True, timeout=30)
    assert done.returncode == 2 and "--garble must be in [0, 1], got 7.0" in done.stderr


@pytest.mark.parametrize("module", ["wsn_ranging_driver.driver_node", "wsn_ranging_driver.emulator"])
def test_executables_print_help(module):
    done = subprocess.run([sys.executable, "-m", module, "--help"], capture_output=True, text=True, timeout=30)
    assert done.returncode == 0 and "usage:" in done.stdout and "--ros-args" in done.stdout


def test_default_params_file_matches_the_declared_parameters_and_validates():
    text = (PACKAGE_ROOT / "config" / "ranging_driver.yaml").read_text()
    values = yaml.safe_load(text)["ranging_driver"]["ros__parameters"]
    assert set(values) == {spec.name for spec in PARAMETERS}
    config = validate({spec.name: coerce(spec, values[spec.name]) for spec in PARAMETERS})
    assert config.dialect == "rtb" and config.port == "/dev/ttyUSB0"


def test_driver_reads_a_params_file(tmp_path):
    params = tmp_path / "driver.yaml"
    params.write_text(yaml.safe_dump({"ranging_driver": {"ros__parameters": {"dialect": "sirf"}}}))
    done = subprocess.run([sys.executable, "-m", "wsn_ranging_driver.driver_node", "--ros-args", "--params-file",
                           str(params)], capture_output=True, text=True, timeout=30)
    assert done.returncode == 2 and "parameter 'dialect'" in done.stderr


def test_variance_follows_quality_and_falls_back_to_range_sigma():
    values = {spec.name: spec.default for spec in PARAMETERS}
    config = validate(values)
    assert config.variance(None) == pytest.approx(0.1 ** 2)
    assert config.variance(1.0) == pytest.approx(0.05 ** 2)
    assert config.variance(0.0) == pytest.approx(1.0 ** 2)
    assert validate({**values, "use_quality": False}).variance(1.0) == pytest.approx(0.1 ** 2)


@pytest.mark.parametrize("name, value", [("max_range", -1.0), ("reconnect_backoff_max", 5.0), ("tag_id", "1x"),
                                         ("baud", 0), ("nlink_nlos_gap_db", 1.0)])
def test_validation_names_the_bad_parameter(name, value):
    values = {spec.name: spec.default for spec in PARAMETERS}
    with pytest.raises(ConfigError) as error:
        validate({**values, name: value})
    assert error.value.name == name


def test_parameter_types_are_checked():
    baud = next(spec for spec in PARAMETERS if spec.name == "baud")
    sigma = next(spec for spec in PARAMETERS if spec.name == "range_sigma")
    assert coerce(sigma, 1) == 1.0
    with pytest.raises(ConfigError, match="parameter 'baud': expected an integer"):
        coerce(baud, "fast")
