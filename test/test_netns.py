"""Several machines, DDS as the distribution engine: the graph split over two simulated hosts.

Two network namespaces joined by a veth pair (10.213.7.1/30 <-> 10.213.7.2/30, addresses that
exist only inside the namespaces this test creates) stand for two machines. Host A plays the bag
and runs another program of the vehicle (a plain rclpy subscriber); host B runs fusion_node. The
ranges cross A -> B, the fused poses B -> A. DDS uses UDP only (no shared memory across "hosts"),
discovery either by multicast (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET; Fast DDS sends its multicast
announcements on every interface, so no multicast route is needed) or with
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST plus ROS_STATIC_PEERS=<the other host>; LOCALHOST without
peers keeps the hosts apart (the control). Skips where namespaces cannot be made.
"""
import json
import os
import random
import shutil
import subprocess
import sys
from contextlib import ExitStack
from pathlib import Path

import pytest

from fixtures.vehicle_listener import READY_LINE
from wsn_fusion_ros.fusion_node import READY_LOG
from wsn_fusion_ros.graph_demo import exe, play_args, process, wait_for_output

ROOT = Path(__file__).resolve().parents[1]
BAG, PARAMS = ROOT / "bags" / "hallway_away", ROOT / "bags" / "hallway_away.yaml"
FUSION_INPUTS = ("/tags/tag_1/ranges", "/camera/detections", "/camera/camera_info")
FIXTURES = Path(__file__).parent / "fixtures"
LISTENER, PROBE = FIXTURES / "vehicle_listener.py", FIXTURES / "udp_probe.py"
ADDRESS = {"a": "10.213.7.1", "b": "10.213.7.2"}  # a private /30 inside our namespaces only
LINK_TIMEOUT_S = 10.0  # a new veth carried traffic within 0.1-1.5 s here
# The control waits this long for a subscriber across the hosts; the cases that do discover
# each other match within about 1 s of both nodes being up.
CONTROL_WAIT_S = 6.0


def _ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10)


@pytest.fixture
def hosts():
    """Two namespaces `a` and `b` linked by a veth pair; deleted again whatever happens."""
    if shutil.which("ip") is None:
        pytest.skip("iproute2 (`ip`) is not installed")
    if os.geteuid() != 0:
        pytest.skip("creating network namespaces needs root")
    tag = f"{os.getpid() % 100000}{random.randint(0, 9)}"
    names = {"a": f"wsn_a_{tag}", "b": f"wsn_b_{tag}"}
    links = {"a": f"wva{tag}", "b": f"wvb{tag}"}
    created = []
    try:
        for host in ("a", "b"):
            made = _ip("netns", "add", names[host])
            if made.returncode != 0:
                pytest.skip(f"`ip netns add` is not allowed here: {made.stderr.strip()}")
            created.append(names[host])
        steps = [("link", "add", links["a"], "netns", names["a"], "type", "veth", "peer", "name",
                  links["b"], "netns", names["b"])]
        for host in ("a", "b"):
            steps += [("-n", names[host], "link", "set", "lo", "up"),
                      ("-n", names[host], "addr", "add", f"{ADDRESS[host]}/30", "dev", links[host]),
                      ("-n", names[host], "link", "set", links[host], "up")]
        for step in steps:
            done = _ip(*step)
            if done.returncode != 0:
                pytest.skip(f"`ip {' '.join(step)}` failed: {done.stderr.strip()}")
        wait_until_link_carries_traffic(names)
        yield {"names": names, "links": links}
    finally:
        for name in created:
            _ip("netns", "del", name)  # removes the veth pair and routes with it


def wait_until_link_carries_traffic(names: dict[str, str]) -> None:
    """A UDP echo from host A to host B and back; fails the test if none comes back in time.

    Starting DDS before this loses the first discovery announcements, and the bag is over
    before the periodic ones find the other host (the flaky runs of issue 15).
    """
    echo = subprocess.Popen(["ip", "netns", "exec", names["b"], sys.executable, str(PROBE),
                             "echo", ADDRESS["b"], "7400"], stdout=subprocess.PIPE, text=True)
    try:
        assert echo.stdout.readline().strip() == "listening", "the UDP echo on host B did not start"
        ping = subprocess.run(["ip", "netns", "exec", names["a"], sys.executable, str(PROBE),
                               "ping", ADDRESS["b"], "7400", str(LINK_TIMEOUT_S)],
                              timeout=LINK_TIMEOUT_S + 10)
        if ping.returncode != 0:
            pytest.fail(f"the veth pair carried no UDP echo A -> B -> A within {LINK_TIMEOUT_S} s")
    finally:
        echo.kill()
        echo.wait()


def rx_bytes(hosts, host: str) -> int:
    shown = _ip("-n", hosts["names"][host], "-s", "-j", "link", "show", "dev", hosts["links"][host])
    return int(json.loads(shown.stdout)[0]["stats64"]["rx"]["bytes"])


def host_env(host: str, discovery: str, domain: int) -> dict[str, str]:
    """The environment of the nodes on one host for a discovery set-up."""
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain),
           "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}  # no shared memory: the hosts share nothing
    env.pop("ROS_STATIC_PEERS", None)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET" if discovery == "subnet" else "LOCALHOST"
    if discovery == "localhost_static_peers":
        env["ROS_STATIC_PEERS"] = ADDRESS["b" if host == "a" else "a"]
    return env


def run_split_graph(hosts, discovery: str, out: Path) -> tuple[dict, int, dict, int]:
    """bag_play and a vehicle subscriber on host A, fusion_node on host B.

    Returns what A received, the bytes A received over the link, the logs and bag_play's exit
    code. Data flows only once the nodes have matched across the hosts; where they never do
    (the control), bag_play gives up after CONTROL_WAIT_S.
    """
    names, domain = hosts["names"], random.randint(150, 230)
    env_a, env_b = (host_env(h, discovery, domain) for h in ("a", "b"))
    crosses = discovery != "localhost"

    def on(host: str, args: list[str]) -> list[str]:
        return ["ip", "netns", "exec", names[host], *args]

    before = rx_bytes(hosts, "a")
    with ExitStack() as stack:
        fusion = stack.enter_context(process(on("b", [exe("fusion_node"), "--ros-args",
                                                      "--params-file", str(PARAMS), "-p",
                                                      "sensor_timeout:=30.0"]),
                                             env_b, out / "fusion_b.log"))
        listener = stack.enter_context(process(on("a", [exe("python"), str(LISTENER),
                                                        str(out / "received.json")]),
                                               env_a, out / "listener_a.log"))
        wait_for_output(fusion, out / "fusion_b.log", READY_LOG)
        if crosses:  # the listener on A has matched fusion_node's publishers on B
            wait_for_output(listener, out / "listener_a.log", READY_LINE)
        player = stack.enter_context(process(
            on("a", play_args(BAG, 6, "--topics", *FUSION_INPUTS,
                              wait_timeout_s=60.0 if crosses else CONTROL_WAIT_S)),
            env_a, out / "play_a.log"))
        player.wait(timeout=90)
    logs = {p.name: p.read_text()[-1500:] for p in out.glob("*.log")}
    received = json.loads((out / "received.json").read_text())
    return received, rx_bytes(hosts, "a") - before, logs, player.returncode


@pytest.mark.parametrize("discovery", ["subnet", "localhost_static_peers"])
def test_fused_pose_crosses_simulated_hosts(hosts, discovery, tmp_path):
    received, wire_bytes, logs, played = run_split_graph(hosts, discovery, tmp_path)
    assert played == 0, logs
    poses = received["fused_pose"]
    # host A got the fused estimates of the bag's 426 ranges from fusion_node on host B
    assert len(poses) > 300, (len(poses), logs)
    assert len(received["odometry"]) == len(poses)
    assert all(-1.0 < x < 4.0 and -2.0 < y < 22.0 for _, x, y, _, _ in poses)  # in the hallway
    assert {row[2] for row in received["odometry"]} == {"tag_1"}
    # ... and they came over the simulated wire: at least a PoseWithCovarianceStamped's bytes each
    assert wire_bytes > 300 * len(poses)


def test_localhost_range_without_peers_stays_on_its_host(hosts, tmp_path):
    """The control: LOCALHOST discovery with no static peers keeps each host's graph apart."""
    received, _, logs, played = run_split_graph(hosts, "localhost", tmp_path)
    gave_up = logs["play_a.log"].splitlines()[-1]
    assert played == 2 and "no subscriber on" in gave_up and "/tags/tag_1/ranges" in gave_up, logs
    assert READY_LINE not in logs["listener_a.log"], logs
    assert received["fused_pose"] == [], logs
