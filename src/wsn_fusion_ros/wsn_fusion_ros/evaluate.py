"""`evaluate`: run the fusion core over a bag, fused and WSN-only; write CSVs, metrics and plots."""
from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

from . import cli
from .evaluation import (BagData, EvaluationError, camera_model, check_anchors, load_bag, metrics,
                         run_tracker, write_estimates)
from .params import MODES, build_config, load_params_file
from .plots import sigma_plot, trajectory_plot
from .tracker import TagTracker

PROG = "evaluate"


def evaluate(bag: Path, params_file: Path, output_dir: Path, mode: str | None = None) -> dict:
    """Evaluate a bag; returns the metrics written to output_dir/metrics.json."""
    flat = load_params_file(params_file)
    if mode:
        flat["mode"] = mode
    config = build_config(flat, require_camera=False)
    tag_id = config.tag_ids[0]
    data = load_bag(bag, config.tag_ids)
    if not data.ranges[tag_id]:
        raise EvaluationError(f"{bag}: no sensor_msgs/Range messages on tags/{tag_id}/ranges")
    check_anchors(config, data)
    if data.frames and config.camera is None and "camera.enabled" not in flat:
        raise EvaluationError("camera.position: bag has camera/detections but the params file has "
                              "no camera settings (or set camera.enabled: false)")
    fused = TagTracker(config, camera_model(config, data.camera_info))
    wsn = TagTracker(dataclasses.replace(config, camera=None), None)
    series = {"wsn": run_tracker(wsn, data.ranges[tag_id], data.frames),
              "fused": run_tracker(fused, data.ranges[tag_id], data.frames)}
    output_dir.mkdir(parents=True, exist_ok=True)
    for name, estimates in series.items():
        write_estimates(output_dir / f"estimates_{name}.csv", estimates)
    result = {name: metrics(estimates, data.truth) for name, estimates in series.items()}
    result["mode"] = config.mode
    result["counts"] = _counts(fused, data)
    (output_dir / "metrics.json").write_text(json.dumps(result, indent=2) + "\n")
    title = f"{bag.name} ({config.mode} mode)"
    trajectory_plot(output_dir / "trajectory.png", series, data.truth, title)
    sigma_plot(output_dir / "sigma.png", series, title)
    return result


def _counts(tracker: TagTracker, data: BagData) -> dict:
    c = tracker.counts
    by_reason = {k: v for k, v in sorted(c.items()) if k.startswith("rejected_")}
    return {
        "ranges": c["ranges"] + sum(v for k, v in c.items() if k.startswith("rejected_ranges")),
        "detections": len(data.frames) + data.malformed_detections,
        "camera_updates": c["camera_updates"],
        "rejected_ranges": sum(v for k, v in c.items() if k.startswith("rejected_ranges")),
        "rejected_detections": sum(v for k, v in c.items() if k.startswith("rejected_detections"))
        + data.malformed_detections,
        "by_reason": by_reason,
        "starts": c["starts"],
        "restarts": c["restarts"],
    }


def main(argv: list[str] | None = None) -> int:
    """Console entry point."""
    parser = cli.parser(PROG, "Run the fusion EKF over a rosbag2 bag (fused and WSN-only) and write "
                        "estimates_fused.csv, estimates_wsn.csv, metrics.json, trajectory.png and "
                        "sigma.png.")
    parser.add_argument("bag", type=Path, help="rosbag2 bag folder or file (MCAP or sqlite3)")
    parser.add_argument("--params-file", type=Path, required=True, help="fusion params YAML")
    parser.add_argument("--output-dir", type=Path, required=True, help="folder for the results")
    parser.add_argument("--mode", choices=MODES, help="override the params file's mode")
    args = parser.parse_args(cli.strip_ros_args(sys.argv[1:] if argv is None else argv))

    def body() -> None:
        result = evaluate(args.bag, args.params_file, args.output_dir, args.mode)
        for name in ("wsn", "fused"):
            m = result[name]
            print(f"{name:5s} " + " ".join(f"{k}={_fmt(m[k])}" for k in
                                           ("rmse_x", "rmse_y", "rmse_2d", "sigma_x_mean", "nees_mean")))
        print(f"wrote {args.output_dir}")

    return cli.run(PROG, body)


def _fmt(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.3f}"


if __name__ == "__main__":
    sys.exit(main())
