"""Registration at scale (issue 14): a full tram car, 150 tags x 10 Hz ranges and four cameras at
10 fps through fusion_node with registration on; ranges applied, drops, CPU share and
range -> event latency.

Prints one Markdown section. fusion_node runs the tram_stop scene's params (8 anchors, the front
camera and three door cameras, the car and door zones, default registration settings) for 150
tags (`--runs TAGSxCAMERASxSHARDS`: fewer tags or cameras, several processes); with N shards
the tags are split over N fusion_node processes (`tag_ids` of each its
share, node names fusion_node_1..N, one params file under `/**`), all of them on the same
camera detections and publishing on the same `registration/events`. This script is the harness
(one process): a sender thread publishes, stamped with the wall time at sending, one range per tag
per 100 ms tick (the anchors in turn; noise-free ranges of the tag's true position) and every
camera's detections each 100 ms (the true box of every tag the camera sees); the main thread
subscribes `registration/events` and `diagnostics`. Each tag walks a 40 s cycle through its door:
waits on the platform, walks into the car, stays, walks out (the phases spread over the tags, so
events arrive all the time). Range -> event latency is the event's receive time minus the send
time of the measurement that confirmed it (matched on `confirmed_stamp`).

usage: bench_registration.py [--quick] [--seconds S] [--runs TAGSxCAMERASxSHARDS ...]
                             [--core TAGSxCAMERAS ...] [--profile TAGSxCAMERAS]
                             [--sort cumulative|tottime]
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import threading
import time
from contextlib import ExitStack
from pathlib import Path

import numpy as np
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import PointCloud2, Range
from std_msgs.msg import Header

from graph_harness import cpu_seconds
from people_detector.detections import Box, encode, rclpy_types
from wsn_fusion_ros.filter.camera import CameraModel
from wsn_fusion_ros.graph_demo import exe, private_ros_env, process
from wsn_fusion_ros.params import NODE_SCHEMA
from wsn_fusion_ros.sim.simulate import scenario_params
from wsn_fusion_ros.sim.scenarios import SCENARIOS
from wsn_fusion_ros.sim.tram import AISLE_X, DOOR_WIDTH, DOORS_Y

TAGS, RATE, FPS, CYCLE_S = 150, 10.0, 10.0, 40.0
WARM_UP_TICKS = 40  # 4 s: the in-process timing leaves out the tags' start (multilateration)
CORE_REPEATS = 5  # in-process timings, the best of which is reported (they vary 1.3x run to run)
SETTLE_S, END_MARGIN_S = 4.0, 3.0  # s: crossings scored from the start + SETTLE_S to the end - END_MARGIN_S
CAMERAS = ("camera", "door_1", "door_2", "door_3")  # the front camera and three door cameras
BODY_HEIGHT, IMAGE = 1.75, (640, 480)
KEEPS_UP_CPU = 0.95  # share of a core: a node above it has no headroom left on a busy computer
SENDER_LATE_S = 1.0  # s: a sender this far behind its schedule did not offer the load
DEFAULT_EXECUTOR = next(spec.default for spec in NODE_SCHEMA if spec.name == "executor")
EVENTS_QOS = QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE,
                        durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
# cycle phases (fraction of CYCLE_S): platform, walk in, inside, walk out, platform
WALK_IN, INSIDE, WALK_OUT, OUT_AGAIN = 0.35, 0.45, 0.85, 0.95


def tag_names(count: int) -> list[str]:
    return [f"tag_{i + 1}" for i in range(count)]


def spots(index: int) -> tuple[np.ndarray, np.ndarray]:
    """A tag's platform and seat spots (tag position, m), on the line through its door."""
    y = DOORS_Y[index % 4] + ((index // 4) % 7 - 3) * (DOOR_WIDTH / 2 - 0.2) / 3
    return (np.array([-1.2 - 0.4 * (index % 3), y]),
            np.array([AISLE_X + 0.5 * ((index // 3) % 3 - 1), y]))


def position(index: int, t: float, count: int) -> np.ndarray:
    """Where tag `index` is at run time t (s)."""
    out, seat = spots(index)
    f = (t / CYCLE_S + index / count) % 1.0
    if f < WALK_IN or f >= OUT_AGAIN:
        return out
    if f < INSIDE:
        return out + (seat - out) * (f - WALK_IN) / (INSIDE - WALK_IN)
    if f < WALK_OUT:
        return seat
    return seat + (out - seat) * (f - WALK_OUT) / (OUT_AGAIN - WALK_OUT)


def true_crossings(count: int, start: float, end: float) -> int:
    """Door crossings (x = 0) of all tags between run times `start` and `end` (s)."""
    total = 0
    for index in range(count):
        inside = None
        for t in np.arange(0.0, end, 0.01):
            now = position(index, t, count)[0] > 0.0
            if inside is not None and now != inside and t >= start:
                total += 1
            inside = now
    return total


def params(count: int, cameras: int, out: Path, executor: str = "") -> tuple[Path, dict]:
    """One params file for every shard (`/**`); the scene's params with `count` tags, the
    first `cameras` of CAMERAS (0: ranges only) and fusion_node's `executor` (default: its
    default)."""
    scene = scenario_params(SCENARIOS["tram_stop"](1))["fusion_node"]["ros__parameters"]
    if executor:
        scene["executor"] = executor
    scene["cameras"] = {k: v for k, v in scene["cameras"].items() if k in CAMERAS[1:cameras]}
    if not scene["cameras"]:
        del scene["cameras"]
    if cameras == 0:
        scene["camera"] = {"enabled": False}
    scene["tag_ids"] = tag_names(count)
    scene["sensor_timeout"] = 30.0  # a shard's first tags wait for the rest during start-up
    path = out / "tram_full.yaml"
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": scene}}, sort_keys=False))
    return path, scene


def camera_models(scene: dict) -> dict[str, CameraModel]:
    if not scene["camera"].get("enabled", True):
        return {}
    specs = {"camera": scene["camera"], **scene.get("cameras", {})}
    fx, fy, cx, cy = scene["camera"]["intrinsics"]
    K, D = [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0], scene["camera"]["distortion"]
    return {spec["frame_id"]: CameraModel.from_pose(K, D, spec["position"], spec["orientation"])
            for name, spec in specs.items() if name in CAMERAS}


def boxes_seen(model: CameraModel, points: list[np.ndarray], centre_height: float) -> list[Box]:
    """The true boxes of the people a camera sees (in front of it, centre in the image)."""
    boxes = []
    for x, y in points:
        (u, v), lam = model.project(np.array([x, y, centre_height]))
        if lam < 0.3 or not (0 <= u < IMAGE[0] and 0 <= v < IMAGE[1]):
            continue
        height = model.focal_length * BODY_HEIGHT / lam
        boxes.append(Box(float(u), float(v), 0.4 * height, height, 0.9))
    return boxes


class Harness:
    """Publishes ranges and detections (sender thread); receives events and diagnostics."""

    def __init__(self, scene: dict, count: int) -> None:
        self.node = rclpy.create_node(f"bench_registration_{os.getpid()}")
        self.count, self.tags = count, tag_names(count)
        self.anchors = {k: np.array(v) for k, v in scene["anchors"].items()}
        self.tag_height = scene["tag_height"]
        self.centre_height = scene["camera"].get("box_centre_height", 0.9)
        self.models = camera_models(scene)
        self.range_pubs = [self.node.create_publisher(Range, f"tags/{tag}/ranges",
                                                      qos_profile_sensor_data)
                           for tag in self.tags]
        self.cloud_pub = self.node.create_publisher(
            PointCloud2, "camera/detections", QoSProfile(depth=10,
                                                         reliability=QoSReliabilityPolicy.RELIABLE))
        self.sent: dict[tuple[str, int], float] = {}  # (tag, stamp us) -> send time
        self.sent_frames: dict[int, float] = {}  # stamp us -> send time
        self.events: list[tuple[float, dict]] = []
        self.diagnostics: dict[str, DiagnosticArray] = {}  # per node name, the latest
        self.node.create_subscription(DiagnosticArray, "registration/events", self._on_event,
                                      EVENTS_QOS)
        self.node.create_subscription(DiagnosticArray, "diagnostics", self._on_diagnostics, 50)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.published = {"ranges": 0, "frames": 0, "boxes": 0}
        self.behind = 0.0  # the sender's worst lag behind its schedule, s
        self.error: Exception | None = None
        self.t0 = 0.0  # wall time of the run's start (the walk's time origin)

    def _on_event(self, msg: DiagnosticArray) -> None:
        values = {kv.key: kv.value for kv in msg.status[0].values}
        self.events.append((time.perf_counter(), values))

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        if msg.status:
            self.diagnostics[msg.status[0].name.split(":")[0]] = msg

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)

    def wait_matched(self, shards: int, timeout: float = 120.0) -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if all(p.get_subscription_count() for p in self.range_pubs) and (
                    not self.models or self.cloud_pub.get_subscription_count() >= shards):
                self.spin_for(2.0)
                return
            self.spin_for(0.2)
        raise RuntimeError("the fusion_node processes were not discovered")

    def _range(self, index: int, anchor: str, stamp_us: int, t: float) -> Range:
        x, y = position(index, t, self.count)
        msg = Range(radiation_type=Range.INFRARED, min_range=0.0, max_range=100.0)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_us, 1_000_000)
        msg.header.stamp.nanosec *= 1000
        msg.header.frame_id = anchor
        msg.range = float(np.linalg.norm(np.array([x, y, self.tag_height]) - self.anchors[anchor]))
        msg.variance = 0.45 ** 2
        return msg

    def run_sender(self, seconds: float) -> threading.Thread:
        """Each 1/RATE s tick: one range of every tag; each camera's frame, staggered."""
        anchors = list(self.anchors)
        frames = list(self.models.items())
        types = rclpy_types()

        def send() -> None:
            try:
                _send()
            except Exception as error:  # noqa: BLE001  (reported by the main thread)
                self.error = error

        def _send() -> None:
            start = time.perf_counter()
            t0 = self.t0 = time.time()
            ticks = int(round(RATE * seconds))
            for k in range(ticks):
                delay = start + k / RATE - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                self.behind = max(self.behind, -delay)
                for i, pub in enumerate(self.range_pubs):
                    stamp_us = time.time_ns() // 1000
                    pub.publish(self._range(i, anchors[(k + i) % len(anchors)], stamp_us,
                                            stamp_us * 1e-6 - t0))
                    self.sent[(self.tags[i], stamp_us)] = time.perf_counter()
                    self.published["ranges"] += 1
                    step = len(self.range_pubs) // max(len(frames), 1)
                    if frames and i % step == 0 and i // step < len(frames):
                        frame_id, model = frames[i // step]
                        stamp_us = time.time_ns() // 1000
                        t = stamp_us * 1e-6 - t0
                        points = [position(j, t, self.count) for j in range(self.count)]
                        boxes = boxes_seen(model, points, self.centre_height)
                        header = Header(frame_id=frame_id)
                        header.stamp.sec, header.stamp.nanosec = divmod(stamp_us, 1_000_000)
                        header.stamp.nanosec *= 1000
                        self.cloud_pub.publish(encode(boxes, header, types))
                        self.sent_frames[stamp_us] = time.perf_counter()
                        self.published["frames"] += 1
                        self.published["boxes"] += len(boxes)
        thread = threading.Thread(target=send, daemon=True)
        thread.start()
        return thread

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def counts(diagnostics: dict[str, DiagnosticArray]) -> dict:
    """Totals over the shards' latest diagnostics: applied ranges, rejections, late drops."""
    total = {"accepted": 0, "rejected": 0, "unsettled": 0, "dropped_late": 0, "tags": 0,
             "camera_updates": 0, "out_of_order": 0}
    for msg in diagnostics.values():
        for i, status in enumerate(msg.status):
            values = {kv.key: kv.value for kv in status.values}
            total["accepted"] += int(values.get("ranges", 0))
            total["tags"] += 1
            total["camera_updates"] += int(values.get("camera_updates", 0))
            total["out_of_order"] += int(values.get("rejected_detections.out_of_order", 0))
            for key, value in values.items():
                if key.startswith("rejected_ranges."):
                    node_wide = key.split(".", 1)[1] in ("out_of_limits", "implausible",
                                                         "stamp_future",
                                                         "stamp_stale", "stamp_unsettled")
                    if i == 0 or not node_wide:
                        total["rejected"] += int(value)
                        if key.endswith("stamp_unsettled"):
                            total["unsettled"] += int(value)
            if i == 0:
                total["dropped_late"] += int(values.get("dropped_late", 0))
    return total


def measure(count: int, shards: int, cameras: int, seconds: float, env: dict, out: Path,
            executor: str = "") -> dict:
    path, scene = params(count, cameras, out, executor)
    tags = tag_names(count)
    with ExitStack() as stack:
        procs = []
        for j in range(shards):
            share = tags[j::shards]
            args = [exe("fusion_node"), "--ros-args", "--params-file", str(path),
                    "-r", f"__node:=fusion_node_{j + 1}",
                    "-p", f"tag_ids:=[{','.join(share)}]"]
            procs.append(stack.enter_context(process(args, env, out / f"shard_{j + 1}.log")))
        harness = Harness(scene, count)
        try:
            harness.wait_matched(shards)
            cpu0 = [cpu_seconds(p.pid) for p in procs]
            me0, wall0 = time.process_time(), time.monotonic()
            thread = harness.run_sender(seconds)
            while thread.is_alive():
                harness.executor.spin_once(timeout_sec=0.05)
            wall = time.monotonic() - wall0
            if harness.error:
                raise RuntimeError(f"sender failed: {harness.error!r}")
            cpu = [(cpu_seconds(p.pid) - c) / wall for p, c in zip(procs, cpu0)]
            harness_cpu = (time.process_time() - me0) / wall
            # every shard has drained once it published diagnostics twice after the last send:
            # the first may come within its reorder window (it left one range per tag unapplied)
            drain0 = time.monotonic()
            for _ in range(2):
                harness.diagnostics.clear()
                while len(harness.diagnostics) < shards and time.monotonic() - drain0 < 120.0:
                    harness.executor.spin_once(timeout_sec=0.05)
            drain = time.monotonic() - drain0
        finally:
            harness.close()
        for j, proc in enumerate(procs):
            if proc.poll() is not None:
                raise RuntimeError(f"fusion_node shard {j + 1} exited early, see "
                                   f"{out / f'shard_{j + 1}.log'}")
    if len(harness.diagnostics) < shards:
        raise RuntimeError(f"diagnostics from {len(harness.diagnostics)} of {shards} shards")
    # the events of door crossings (not first determinations) from SETTLE_S on, against the
    # true crossings in that window (one that late in the run that its event could not come yet
    # is left out: END_MARGIN_S)
    window = (SETTLE_S, seconds - END_MARGIN_S)
    fused = [(received, v) for received, v in harness.events if v.get("filter") == "fused"
             and v.get("previous") in ("inside", "outside")
             and window[0] <= float(v["crossing_stamp"]) - harness.t0 < window[1]]
    latencies = []
    for received, values in fused:
        stamp_us = round(float(values["confirmed_stamp"]) * 1e6)
        sent = harness.sent.get((values["tag_id"], stamp_us))
        if sent is None:  # confirmed by a camera frame
            sent = harness.sent_frames.get(stamp_us)
        if sent is not None:
            latencies.append(received - sent)
    return {**counts(harness.diagnostics), **harness.published, "cpu": cpu,
            "harness_cpu": harness_cpu, "seconds": seconds, "drain": drain, "behind": harness.behind,
            "events": len(fused), "latencies": latencies, "shards": shards, "tags_n": count,
            "cameras": cameras, "executor": executor or DEFAULT_EXECUTOR,
            "crossings": true_crossings(count, *window)}


def in_process(count: int, cameras: int, out: Path, ticks: int = 20, profile: str = ""
               ) -> dict:
    """The same load straight into the fusion core (LiveFusion, no ROS) for `ticks` after
    WARM_UP_TICKS (every tag started, its stamps settled): CPU per range (ranges and
    registration) and per camera frame (association included)."""
    import math as _math

    from wsn_fusion_ros.evaluation import camera_models as core_cameras
    from wsn_fusion_ros.filter.live import LiveFusion, compile_kernels
    from wsn_fusion_ros.filter.tracker import RangeMeasurement
    from wsn_fusion_ros.params import build_config, load_params_file

    path, scene = params(count, cameras, out)
    single = out / "in_process.yaml"
    single.write_text(yaml.safe_dump({"fusion_node": yaml.safe_load(path.read_text())["/**"]}))
    config = build_config(load_params_file(single))
    compile_kernels()  # as fusion_node does: no kernel loads from numba's cache in the timing
    fusion = LiveFusion(config, core_cameras(config, {}), reorder_window=0.0,
                        time_jump=_math.inf)
    anchors = {k: np.array(v) for k, v in scene["anchors"].items()}
    names, models = list(anchors), camera_models(scene)
    base = time.time()
    spent = {"ranges": 0.0, "frames": 0.0, "n_ranges": 0, "n_frames": 0}
    profiler = None
    for k in range(WARM_UP_TICKS + ticks):
        if profile and k == WARM_UP_TICKS:
            import cProfile
            profiler = cProfile.Profile()
        t = k / RATE
        ranges = []  # the tick's measurements are made before the clock runs: only the fusion
        for i in range(count):  # is timed
            x, y = position(i, t, count)
            anchor = names[(k + i) % len(names)]
            distance = float(np.linalg.norm(np.array([x, y, scene["tag_height"]]) - anchors[anchor]))
            ranges.append(RangeMeasurement(base + t + i * 1e-5, anchor, distance, 0.2))
        frames = [(base + t + 0.05 + j * 1e-3, frame_id,
                   boxes_seen(model, [position(i, t, count) for i in range(count)],
                              scene["camera"]["box_centre_height"]))
                  for j, (frame_id, model) in enumerate(models.items())]
        if profiler:
            profiler.enable()  # the fusion's calls only, as the timing
        start = time.process_time()
        for i, m in enumerate(ranges):
            fusion.add_range(f"tag_{i + 1}", m, m.stamp, m.stamp)
        middle = time.process_time()
        for stamp, frame_id, boxes in frames:
            fusion.add_detections(stamp, boxes, stamp, frame_id, stamp)
        if profiler:
            profiler.disable()
        if k >= WARM_UP_TICKS:
            spent["ranges"] += middle - start
            spent["frames"] += time.process_time() - middle
            spent["n_ranges"] += count
            spent["n_frames"] += len(models)
    if profiler:
        import pstats
        print(f"profile of {ticks} ticks of {count} tags x {cameras} cameras ({profile}):",
              file=sys.stderr)
        pstats.Stats(profiler, stream=sys.stderr).sort_stats(profile).print_stats(20)
    per_range = spent["ranges"] / spent["n_ranges"]
    per_frame = spent["frames"] / spent["n_frames"] if spent["n_frames"] else 0.0
    return {"tags_n": count, "cameras": cameras, "per_range": per_range, "per_frame": per_frame,
            "core_share": per_range * count * RATE + per_frame * len(models) * FPS}


def best_of(timings: list[dict]) -> dict:
    """The least CPU per range and per frame of repeated in-process timings (a busy machine
    only ever adds), and the core share they need."""
    best = dict(timings[0], per_range=min(t["per_range"] for t in timings),
                per_frame=min(t["per_frame"] for t in timings))
    best["core_share"] = (best["per_range"] * best["tags_n"] * RATE
                          + best["per_frame"] * best["cameras"] * FPS)
    return best


def percentile(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(math.ceil(q / 100 * len(ordered))) - 1)]


def not_applied(run: dict) -> int:
    """Ranges published and never applied, beyond those that only teach the stamp policy."""
    return run["ranges"] - run["accepted"] - run["unsettled"]


def keeps_up(run: dict) -> bool:
    """Whether the run's fusion_node processes kept up: every range applied, each below
    KEEPS_UP_CPU of a core."""
    return not_applied(run) == 0 and max(run["cpu"]) < KEEPS_UP_CPU


def where_one_node_stops(runs: list[dict]) -> list[str]:
    """A sentence per load with one shard: whether one node keeps up, and what sharding did."""
    lines = []
    for r in (r for r in runs if r["shards"] == 1):
        load = f"{r['tags_n']} tags × {r['cameras']} cameras" + (
            f", executor {r['executor']}" if r["executor"] != DEFAULT_EXECUTOR else "")
        verdict = (f"one fusion_node keeps up ({r['cpu'][0]:.0%} of a core)" if keeps_up(r) else
                   f"one fusion_node does not keep up ({r['cpu'][0]:.0%} of a core, "
                   f"{not_applied(r)} ranges not applied)")
        sharded = [s for s in runs if s["shards"] > 1 and (s["tags_n"], s["cameras"],
                                                           s["executor"])
                   == (r["tags_n"], r["cameras"], r["executor"])]
        for s in sharded:
            verdict += (f"; {s['shards']} shards {'keep' if keeps_up(s) else 'do not keep'} up "
                        f"({' + '.join(f'{c:.0%}' for c in s['cpu'])}, {not_applied(s)} not "
                        "applied)")
        late = [f"{s['shards']} shard(s) {s['behind']:.1f} s" for s in [r, *sharded]
                if s["behind"] > SENDER_LATE_S]
        if late:  # the harness shares the cores: then it did not offer the load on time
            verdict += f" (the sender fell behind its schedule with {', '.join(late)})"
        lines.append(f"- {load}: {verdict}.")
    return ["", *lines] if lines else []


def report(runs: list[dict], core: list[dict], command: str) -> str:
    lines = [
        "## Registration at scale: a full tram car, 150 tags × 10 Hz, four cameras "
        "(bench/bench_registration.py)",
        "",
        f"`{command}` (each run TAGS×CAMERAS×SHARDS: the tags split over SHARDS fusion_node "
        "processes). The tram_stop "
        "scene's params (8 anchors, front camera + three door cameras at 10 fps, car and door "
        "zones, default registration settings); one harness process publishes one range per tag "
        "per 100 ms (noise-free, the anchors in turn, stamped with the wall time at sending) and "
        "each camera's true boxes of every tag it sees, and subscribes `registration/events` and "
        "`diagnostics`. Each tag walks through its door in a 40 s cycle (platform, in, seat, "
        "out). Counts come from the nodes' diagnostics; CPU is utime+stime from /proc over the "
        "sending time, as a share of one core (2-core machine, shared with the harness and other "
        "work); range → event latency is event receipt minus the send time of the measurement "
        "that confirmed it (`confirmed_stamp`).",
        "",
        "| tags × cameras | shards | executor | ranges published | applied | rejected (of them stamp settling) | dropped late | "
        "not applied | camera frames (boxes) | camera updates (frames refused out of order) | fusion_node CPU | keeps up | harness CPU | "
        "sender behind | crossing events / door crossings | range → event p50 / p99 / max |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in runs:
        cpu = " + ".join(f"{c * 100:.0f} %" for c in r["cpu"])
        lat = r["latencies"]
        lines.append(
            f"| {r['tags_n']} × {r['cameras']} | {r['shards']} | {r['executor']} | {r['ranges']} | {r['accepted']} | {r['rejected']} "
            f"({r['unsettled']}) | {r['dropped_late']} | {not_applied(r)} | {r['frames']} "
            f"({r['boxes']}) | {r['camera_updates']} ({r['out_of_order']}) | {cpu} | {'yes' if keeps_up(r) else 'no'} | "
            f"{r['harness_cpu'] * 100:.0f} % | {r['behind']:.2f} s | "
            f"{r['events']} / {r['crossings']} | {percentile(lat, 50) * 1e3:.0f} / "
            f"{percentile(lat, 99) * 1e3:.0f} / {max(lat, default=float('nan')) * 1e3:.0f} ms |")
    lines += ["", "`not applied` = published − applied − the first ranges of each tag that only "
              "teach the stamp policy its clock offset; zero dropped ranges means it is 0. "
              f"`crossing events / door crossings`: fused boarded/alighted events of a door "
              f"crossing (not a first determination) whose crossing stamp is from {SETTLE_S:.0f} s "
              f"after the start to {END_MARGIN_S:.0f} s before the end, and the tags' true "
              "crossings in that window. Latency is over those events. `keeps up`: no range "
              f"left unapplied and every shard below {KEEPS_UP_CPU:.0%} of a core."]
    lines += where_one_node_stops(runs)
    if core:
        lines += ["", "The same load straight into the fusion core in this process (LiveFusion, no "
                  "ROS; CPU time per measurement over 2 s after 4 s of warm-up, the best of "
                  f"{CORE_REPEATS} runs, and the core share that 10 Hz ranges and 10 fps per "
                  "camera need):", "",
                  "| tags × cameras | per range (ranges + registration) | per camera frame "
                  "(association, image tracks, updates) | core share needed |",
                  "|---|---|---|---|"]
        lines += [f"| {c['tags_n']} × {c['cameras']} | {c['per_range'] * 1e6:.0f} µs | "
                  f"{c['per_frame'] * 1e3:.1f} ms | {c['core_share'] * 100:.0f} % |" for c in core]
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="20 s instead of 60 s")
    parser.add_argument("--seconds", type=float, help="sending time, s (default 60)")
    parser.add_argument("--runs", nargs="+", default=[f"{TAGS}x0x1", f"{TAGS}x4x1", f"{TAGS}x4x2",
                                                      f"{2 * TAGS}x4x1", f"{2 * TAGS}x4x2",
                                                      f"{TAGS}x4x1:single_threaded"],
                        help="runs TAGSxCAMERASxSHARDS[:EXECUTOR] (fusion_node's executor "
                             "parameter; default 150x0x1 150x4x1 150x4x2 300x4x1 300x4x2 "
                             "150x4x1:single_threaded)")
    parser.add_argument("--core", nargs="*", default=[f"{TAGS}x0", f"{TAGS}x1", f"{TAGS}x4",
                                                      f"{2 * TAGS}x4"],
                        help="in-process timings TAGSxCAMERAS (default 150x0 150x1 150x4 300x4)")
    parser.add_argument("--profile", metavar="TAGSxCAMERAS",
                        help="only profile the in-process load (cProfile, on stderr)")
    parser.add_argument("--sort", default="cumulative", choices=("cumulative", "tottime"),
                        help="order of the profile's functions (default cumulative)")
    args = parser.parse_args()
    if args.profile:
        tags, cameras = (int(v) for v in args.profile.split("x"))
        with tempfile.TemporaryDirectory(prefix="bench_registration_") as tmp:
            in_process(tags, cameras, Path(tmp), profile=args.sort)
        return 0
    seconds = args.seconds or (20.0 if args.quick else 60.0)
    env = private_ros_env()
    os.environ.update(env)
    runs, core = [], []
    with tempfile.TemporaryDirectory(prefix="bench_registration_") as tmp:
        out = Path(tmp)
        rclpy.init()
        try:
            for run in args.runs:
                load, _, executor = run.partition(":")
                tags, cameras, shards = (int(v) for v in load.split("x"))
                print(f"run {run} ...", file=sys.stderr, flush=True)
                runs.append(measure(tags, shards, cameras, seconds, env, out, executor))
            for run in args.core:
                tags, cameras = (int(v) for v in run.split("x"))
                print(f"in process {run} ...", file=sys.stderr, flush=True)
                core.append(best_of([in_process(tags, cameras, out) for _ in range(CORE_REPEATS)]))
        except RuntimeError as error:
            for log in sorted(out.glob("*.log")):
                sys.stderr.write(f"--- {log.name}\n{log.read_text()[-2000:]}")
            print(f"bench_registration: error: {error}", file=sys.stderr)
            return 1
        finally:
            rclpy.try_shutdown()
    command = "python bench/bench_registration.py " + " ".join(sys.argv[1:])
    print(report(runs, core, command.strip()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
