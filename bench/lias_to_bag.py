"""Convert the LIAS-CUHKSZ planar UWB data set (../shared/data/uwb-lias-planar) into a bag.

Writes `tags/tag_<n>/ranges` (one sensor_msgs/Range per anchor and epoch, 100 Hz) and
`ground_truth/pose` (motion capture, with the tag's offset on the trolley applied), plus the fusion
params file with the data set's anchor coordinates. Ranges only: there is no camera.
Usage: python bench/lias_to_bag.py [--run fast|mid] [--tag 0] [--max-seconds S] OUTPUT_BAG
"""
from __future__ import annotations

import argparse
import csv
import sys
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import yaml
from scipy.spatial.transform import Rotation

from wsn_fusion_ros.bag import bagio
from wsn_fusion_ros.sim.simulate import T, header

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "uwb-lias-planar"
ANCHORS = [(-3.4203, 3.0053, 1.0442), (0.0016, 3.0110, 1.0446), (3.6056, 2.9795, 1.0463),
           (3.6011, -0.0008, 1.0422), (3.5674, -3.0087, 1.0443), (-0.0072, -2.9652, 1.0444),
           (-3.4673, -2.9587, 1.0445), (-3.4858, -0.0098, 1.0457)]
TAG_OFFSETS = [(-0.0689, -0.1423, 0.0011), (-0.0750, 0.1402, 0.0016), (0.2034, 0.1451, -0.0008)]
RANGE_SIGMA = 0.15  # m, about the spread of range minus motion-capture distance; per-anchor
# biases (the data set's README reports 0.05-0.34 m) are not modelled


def _seconds(text: str) -> float:
    return datetime.strptime(text, "%Y-%m-%d %H:%M:%S.%f").replace(tzinfo=timezone.utc).timestamp()


def _rows(path: Path) -> list[list[str]]:
    with path.open() as handle:
        return [row for row in csv.reader(handle) if row and row[0][:1].isdigit()]


def tag_truth(run: str, tag: int) -> list[tuple[float, float, float, float]]:
    """(t, x, y, z) of the tag from the motion capture of the trolley."""
    truth = []
    for row in _rows(DATA / f"motion_capture_dynamic_exp_{run}.csv"):
        centre = np.array([float(v) for v in row[1:4]])
        # The columns are the README's (w, x, y, z): so read, the body's z axis points down in
        # every frame and its x axis along the travel. The README's body frame is z-up, the
        # motion capture's body frame turned 180 deg about x: an offset (x, y, z) is (x, -y, -z)
        # there. bench/lias_offsets.py checks it: ranges minus truth spread 0.07-0.09 m with it
        # (all three tags; fitted offsets agree within 1-4 cm), 0.12-0.18 m with the order
        # (x, y, z, w) read before, which put tag 2 0.30 m off.
        w, qx, qy, qz = (float(v) for v in row[4:8])
        x, y, z = TAG_OFFSETS[tag]
        tag_xyz = centre + Rotation.from_quat([qx, qy, qz, w]).apply([x, -y, -z])
        truth.append((_seconds(row[0]), *tag_xyz))
    return truth


def convert(run: str, tag: int, output: Path, max_seconds: float | None = None) -> Path:
    """Write the bag (the first `max_seconds` of ranges, or all) and its params file; returns the
    params path."""
    tag_id = f"tag_{tag}"
    truth = tag_truth(run, tag)
    ranges_topic = f"/tags/{tag_id}/ranges"
    with bagio.BagWriter(output) as bag:
        bag.add_topic(ranges_topic, "sensor_msgs/msg/Range", bagio.SENSOR_DATA)
        bag.add_topic("/ground_truth/pose", "geometry_msgs/msg/PoseStamped", bagio.RELIABLE)
        records = []
        uwb = _rows(DATA / f"UWB_dynamic_exp_{run}.csv")
        end = _seconds(uwb[0][0]) + max_seconds if max_seconds else float("inf")
        for row in uwb:
            stamp = _seconds(row[0])
            if stamp > end:
                break
            for anchor in range(len(ANCHORS)):
                cell = row[1 + 3 * anchor + tag]
                if not cell:  # no range to this anchor in this epoch
                    continue
                distance = float(cell)
                msg = T["sensor_msgs/msg/Range"](
                    header=header(stamp, f"anchor_{anchor}"), radiation_type=2, field_of_view=6.28,
                    min_range=0.0, max_range=30.0, range=distance, variance=RANGE_SIGMA**2)
                records.append((stamp, ranges_topic, msg))
        for stamp, x, y, z in (t for t in truth if t[0] <= end):
            pose = T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=x, y=y, z=z),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
            records.append((stamp, "/ground_truth/pose",
                            T["geometry_msgs/msg/PoseStamped"](header=header(stamp, "map"), pose=pose)))
        for stamp, topic, msg in sorted(records, key=lambda r: r[0]):
            bag.write(topic, msg, int(round(stamp * 1e9)))
    params = {"fusion_node": {"ros__parameters": {
        "tag_ids": [tag_id], "tag_height": round(float(np.mean([t[3] for t in truth])), 4),
        "range_sigma": RANGE_SIGMA, "process_noise_q": 0.5, "camera": {"enabled": False},
        "anchors": {f"anchor_{i}": list(a) for i, a in enumerate(ANCHORS)}}}}
    params_path = output.with_suffix(".yaml")
    params_path.write_text(yaml.safe_dump(params, sort_keys=False, default_flow_style=None))
    return params_path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("output", type=Path)
    parser.add_argument("--run", choices=("fast", "mid"), default="fast")
    parser.add_argument("--tag", type=int, choices=(0, 1, 2), default=0)
    parser.add_argument("--max-seconds", type=float, help="convert only the first seconds")
    args = parser.parse_args()
    if not DATA.is_dir():
        print(f"lias_to_bag: error: {DATA} not found", file=sys.stderr)
        return 2
    print(convert(args.run, args.tag, args.output, args.max_seconds))
    return 0


if __name__ == "__main__":
    sys.exit(main())
