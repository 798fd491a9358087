"""`simulate`: write a seeded scenario (ranges, detections, camera_info, ground truth) to a bag,
the fusion params that describe it, and beside them whose each box is (module `identity`)."""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from people_detector import detections

from ..bag import bagio

from .. import cli
from .appearance import descriptors
from .identity import identity_rows, write_identity
from ..params import NODE_NAME
from .deployments import with_uwb_errors
from .scenarios import SCENARIOS
from .simulation import Scenario, SimulatedRun, simulate
from .uwb import RANGE_LIMIT
from .tram import registration_params as tram_registration

# registration.* params (zones, interior) of the scenarios that have a vehicle
REGISTRATION = {"tram_stop": tram_registration}

T = bagio.TYPESTORE.types
PROG = "simulate"
APPEARANCE_STREAM = 27  # the appearance descriptors' random stream: seed + this


def header(stamp: float, frame_id: str) -> Any:
    """A rosbags std_msgs/Header."""
    sec, nanosec = bagio.stamp_parts(stamp)
    return T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id=frame_id)


def _range_msg(m: Any) -> Any:
    return T["sensor_msgs/msg/Range"](header=header(m.stamp, m.anchor_id), radiation_type=2,
                                      field_of_view=2 * np.pi, min_range=0.0, max_range=RANGE_LIMIT,
                                      range=m.distance, variance=m.variance)


def _camera_info(stamp: float, scenario: Scenario, frame_id: str) -> Any:
    fx, fy, cx, cy = scenario.intrinsics
    width, height = scenario.image_size
    K = np.array([fx, 0, cx, 0, fy, cy, 0, 0, 1], dtype=float)
    P = np.array([fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1, 0], dtype=float)
    roi = T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                do_rectify=False)
    return T["sensor_msgs/msg/CameraInfo"](
        header=header(stamp, frame_id), height=height, width=width,
        distortion_model="plumb_bob", d=np.array(scenario.distortion, dtype=float), k=K,
        r=np.eye(3).ravel(), p=P, binning_x=0, binning_y=0, roi=roi)


def _truth_msg(stamp: float, x: float, y: float, yaw: float, tag_height: float) -> Any:
    point = T["geometry_msgs/msg/Point"](x=x, y=y, z=tag_height)
    q = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=float(np.sin(yaw / 2)),
                                          w=float(np.cos(yaw / 2)))
    return T["geometry_msgs/msg/PoseStamped"](header=header(stamp, "map"),
                                              pose=T["geometry_msgs/msg/Pose"](position=point,
                                                                               orientation=q))


def truth_topic(tag_id: str, tag_ids: tuple[str, ...]) -> str:
    """Ground-truth topic of a tag: `ground_truth/pose`, or under `tags/<tag_id>/` for several."""
    return "ground_truth/pose" if len(tag_ids) == 1 else f"tags/{tag_id}/ground_truth/pose"


def write_bag(run: SimulatedRun, path: Path, appearance: bool = False) -> None:
    """Write a simulated run as an MCAP bag with the topics of DESIGN.md §4; with `appearance`
    each box carries its appearance descriptor (module `appearance`, from a random stream of its
    own: the other draws of a seed are the same with or without it)."""
    scenario, types = run.scenario, detections.rosbags_types(bagio.TYPESTORE)
    tag_ids = scenario.tag_ids
    records = [(m.stamp, f"/tags/{tag}/ranges", _range_msg(m))
               for tag, ranges in run.ranges.items() for m in ranges]
    looks = (descriptors(run.frames, run.identities, scenario.image_size[0],
                         np.random.default_rng([scenario.seed, APPEARANCE_STREAM]))
             if appearance else [None] * len(run.frames))
    for (stamp, boxes, frame_id), look in zip(run.frames, looks, strict=True):
        name = frame_id.removesuffix("_optical")
        cloud = detections.encode(boxes, header(stamp, frame_id), types, look)
        records += [(stamp, f"/{name}/detections", cloud),
                    (stamp, f"/{name}/camera_info", _camera_info(stamp, scenario, frame_id))]
    records += [(s, "/" + truth_topic(tag, tag_ids), _truth_msg(s, x, y, yaw, scenario.tag_height))
                for tag, truth in run.truth.items() for s, x, y, yaw in truth]
    records.sort(key=lambda r: r[0])
    with bagio.BagWriter(path) as bag:
        for tag in tag_ids:
            bag.add_topic(f"/tags/{tag}/ranges", "sensor_msgs/msg/Range", bagio.SENSOR_DATA)
            bag.add_topic("/" + truth_topic(tag, tag_ids), "geometry_msgs/msg/PoseStamped",
                          bagio.RELIABLE)
        for name, _, _ in scenario.cameras():
            bag.add_topic(f"/{name}/detections", "sensor_msgs/msg/PointCloud2", bagio.RELIABLE)
            bag.add_topic(f"/{name}/camera_info", "sensor_msgs/msg/CameraInfo", bagio.SENSOR_DATA)
        for stamp, topic, msg in records:
            bag.write(topic, msg, int(round(stamp * 1e9)))


def scenario_params(scenario: Scenario, mode: str = "sequential") -> dict:
    """The fusion params YAML (as a dict) that describes a scenario."""
    (_, position, orientation), *others = scenario.cameras()
    parameters = {
        "tag_ids": list(scenario.tag_ids),
        "tag_height": scenario.tag_height,
        "mode": mode,
        "range_sigma": scenario.datasheet_sigma,
        "anchors": {k: [float(v) for v in xyz] for k, xyz in scenario.anchors.items()},
        "camera": {
            "frame_id": "camera_optical",
            "position": [float(v) for v in position],
            "orientation": _quaternion(orientation),
            "intrinsics": [float(v) for v in scenario.intrinsics],
            "distortion": [float(v) for v in scenario.distortion],
            "sigma_obj": 0.2,
            "measurement": scenario.camera_measurement,
            **dict(scenario.camera_association),
        },
    }
    if others:
        parameters["cameras"] = {
            name: {"frame_id": f"{name}_optical", "position": [float(v) for v in position],
                   "orientation": _quaternion(orientation)}
            for name, position, orientation in others}
    if scenario.name in REGISTRATION:
        parameters["registration"] = REGISTRATION[scenario.name]()
    return {NODE_NAME: {"ros__parameters": parameters}}


def _quaternion(q: Any) -> list[float]:
    return [round(float(v), 9) for v in q]


def main(argv: list[str] | None = None) -> int:
    """Console entry point."""
    parser = cli.parser(PROG, "Write a seeded simulated scenario to a rosbag2 (MCAP) bag and the "
                        "fusion params file that describes it.")
    parser.add_argument("--scenario", choices=sorted(SCENARIOS), default="hallway_away")
    parser.add_argument("--seed", type=int, default=1, help="random seed (same seed, same bag)")
    parser.add_argument("--output", "-o", type=Path, required=True, help="bag folder to create")
    parser.add_argument("--params-out", type=Path, help="params YAML to write (default: "
                        "<output>.yaml)")
    parser.add_argument("--identity-out", type=Path, help="identity CSV to write, whose each box "
                        "is (default: <output>.identity.csv)")
    parser.add_argument("--appearance", action="store_true", help="give each box an appearance "
                        "descriptor (field appearance of the detections, module sim.appearance)")
    parser.add_argument("--range-errors", choices=("scenario", "uwb"), default="scenario",
                        help="the scenario's own range errors, or uwb: as real UWB has them "
                        "(per-anchor biases 0.1-0.3 m, correlated errors with time constants "
                        "0.5-3 s, NLOS excess paths; module sim.uwb)")
    args = parser.parse_args(cli.strip_ros_args(sys.argv[1:] if argv is None else argv))

    def body() -> None:
        scenario = SCENARIOS[args.scenario](args.seed)
        if args.range_errors == "uwb" and scenario.uwb is None:
            scenario = with_uwb_errors(scenario)
        run = simulate(scenario)
        write_bag(run, args.output, args.appearance)
        params_path = args.params_out or args.output.with_suffix(".yaml")
        params_path.write_text(yaml.safe_dump(scenario_params(scenario), sort_keys=False, default_flow_style=None))
        identity_path = args.identity_out or args.output.with_suffix(".identity.csv")
        write_identity(identity_path, identity_rows(run.frames, run.identities))
        ranges = sum(len(r) for r in run.ranges.values())
        print(f"wrote {args.output} ({len(run.ranges)} tag(s), {ranges} ranges, {len(run.frames)} "
              f"frames), {params_path} and {identity_path}")

    return cli.run(PROG, body)


if __name__ == "__main__":
    sys.exit(main())
