"""`evaluate`: run the fusion core over a bag, fused and WSN-only; write CSVs, metrics and plots."""
from __future__ import annotations

import json
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from . import cli
from .evaluation import (BagData, EvaluationError, box_owner_fractions, camera_models, check_ranges,
                         load_bag, metrics, run_fusion, wrong_assignment_fraction, write_estimates)
from .sim.identity import read_identity
from .params import MODES, build_config, load_params_file
from .plots import sigma_plot, trajectory_plot
from . import registration_report

PROG = "evaluate"
BODY_CENTRE_HEIGHT = 0.9  # m, where a person's box centre is, for scoring assignments
METRIC_KEYS = ("rmse_x", "rmse_y", "rmse_2d", "sigma_x_mean", "sigma_y_mean", "nees_mean")


def evaluate(bag: Path, params_file: Path, output_dir: Path, mode: str | None = None,
             identity_file: Path | None = None) -> dict:
    """Evaluate a bag; returns the metrics written to output_dir/metrics.json.

    One tag: the files go to output_dir. Several: per tag into output_dir/<tag_id>/, and the
    top-level "fused"/"wsn" metrics are the means over the tags. With the simulator's identity
    CSV (`identity_file`, default `<bag>.identity.csv` where it exists) the share of camera
    updates that used the right person's box is scored too.
    """
    flat = load_params_file(params_file)
    if mode:
        flat["mode"] = mode
    config = build_config(flat, require_camera=False)
    data = load_bag(bag, config.tag_ids)
    _check(bag, config, flat, data)
    cameras = camera_models(config, data.camera_infos)
    transitions: list = []
    learned: dict = {}
    series, counts = run_fusion(config, cameras, data, transitions, learned)
    output_dir.mkdir(parents=True, exist_ok=True)
    per_tag = {}
    for tag, tag_series in series.items():
        folder = output_dir if len(series) == 1 else output_dir / tag
        per_tag[tag] = _write_tag(folder, tag_series, data.truth[tag], f"{bag.name} {tag} "
                                  f"({config.mode} mode)")
    result = dict(per_tag[config.tag_ids[0]]) if len(series) == 1 else {
        "fused": _mean(per_tag, "fused"), "wsn": _mean(per_tag, "wsn"), "tags": per_tag}
    result["mode"] = config.mode
    result["fused_to_wsn_rmse_2d"] = _ratio(result["fused"]["rmse_2d"], result["wsn"]["rmse_2d"])
    result["counts"] = _counts(sum(counts.values(), Counter()) + data.counts, data)
    result["range_errors"] = learned
    if cameras:
        result["wrong_assignment_fraction"] = wrong_assignment_fraction(
            series, data.truth, cameras, BODY_CENTRE_HEIGHT)
        identity_file = identity_file or _beside(bag, ".identity.csv")
        if identity_file.exists():
            result |= box_owner_fractions(series, read_identity(identity_file))
    if config.registration:
        result["registration"] = _registration(output_dir, transitions, data, config, bag.name)
    (output_dir / "metrics.json").write_text(json.dumps(result, indent=2) + "\n")
    return result


def _registration(output_dir: Path, transitions: list, data: BagData, config, title: str
                  ) -> dict | None:
    """registration_events.csv, registration.png and the scores against the ground truth."""
    registration_report.write_events(output_dir / "registration_events.csv", transitions)
    truth = {tag: track for tag, track in data.truth.items() if track}
    if not truth:
        return None
    registration_report.timeline_plot(output_dir / "registration.png", transitions, truth,
                                      config.registration, f"{title}: registration")
    return registration_report.score(transitions, truth, config.registration)


def _beside(bag: Path, suffix: str) -> Path:
    """`<bag><suffix>` next to a bag folder (or bag file)."""
    return bag.with_name((bag.stem if bag.is_file() else bag.name) + suffix)


def _check(bag: Path, config, flat: dict, data: BagData) -> None:
    check_ranges(bag, config, data)
    if data.frames and config.camera is None and "camera.enabled" not in flat:
        raise EvaluationError("camera.position: bag has camera/detections but the params file has "
                              "no camera settings (or set camera.enabled: false)")


def _write_tag(folder: Path, series: dict, truth: list, title: str) -> dict:
    folder.mkdir(parents=True, exist_ok=True)
    for name, estimates in series.items():
        write_estimates(folder / f"estimates_{name}.csv", estimates)
    if series["fused"]:
        trajectory_plot(folder / "trajectory.png", series, truth, title)
        sigma_plot(folder / "sigma.png", series, title)
    return {name: metrics(estimates, truth) for name, estimates in series.items()}


def _mean(per_tag: dict, name: str) -> dict:
    means = {}
    for key in METRIC_KEYS:
        values = [m[name][key] for m in per_tag.values() if m[name][key] is not None]
        means[key] = float(np.mean(values)) if values else None
    means["updates"] = sum(m[name]["updates"] for m in per_tag.values())
    return means


def _counts(c: Counter, data: BagData) -> dict:
    rejected_ranges = sum(v for k, v in c.items() if k.startswith("rejected_ranges"))
    return {
        "ranges": sum(len(ranges) for ranges in data.ranges.values()),
        "detections": len(data.frames) + data.malformed_detections,
        "camera_updates": c["camera_updates"],
        "rejected_ranges": rejected_ranges,
        "rejected_detections": sum(v for k, v in c.items() if k.startswith("rejected_detections"))
        + data.malformed_detections,
        "by_reason": {k: v for k, v in sorted(c.items()) if k.startswith("rejected_")},
        "starts": c["starts"],
        "restarts": c["restarts"],
        "integrity_resets": c["integrity_resets"],
        "time_jump_resets": c["time_jump_resets"],
        "camera_tracks": {k.split(".", 1)[1]: v for k, v in sorted(c.items())
                          if k.startswith("camera_tracks.")},
    }


def main(argv: list[str] | None = None) -> int:
    """Console entry point."""
    parser = cli.parser(PROG, "Run the fusion EKF over a rosbag2 bag (fused and WSN-only) and write "
                        "estimates_fused.csv, estimates_wsn.csv, metrics.json, trajectory.png and "
                        "sigma.png (per tag in <output-dir>/<tag_id>/ when several are tracked); with "
                        "registration zones also registration_events.csv and registration.png.")
    parser.add_argument("bag", type=Path, help="rosbag2 bag folder or file (MCAP or sqlite3)")
    parser.add_argument("--params-file", type=Path, required=True, help="fusion params YAML")
    parser.add_argument("--output-dir", type=Path, required=True, help="folder for the results")
    parser.add_argument("--mode", choices=MODES, help="override the params file's mode")
    parser.add_argument("--identity", type=Path, help="the simulator's identity CSV of the boxes, "
                        "to score the right box per camera update (default: <bag>.identity.csv "
                        "where it exists)")
    args = parser.parse_args(cli.strip_ros_args(sys.argv[1:] if argv is None else argv))

    def body() -> None:
        if args.identity is not None and not args.identity.exists():
            raise EvaluationError(f"--identity {args.identity}: no such file")
        result = evaluate(args.bag, args.params_file, args.output_dir, args.mode, args.identity)
        for name in ("wsn", "fused"):
            m = result[name]
            print(f"{name:5s} " + " ".join(f"{k}={_fmt(m[k])}" for k in
                                           ("rmse_x", "rmse_y", "rmse_2d", "sigma_x_mean", "nees_mean")))
        print(" ".join(f"{k}={_fmt(result.get(k))}" for k in (
            "fused_to_wsn_rmse_2d", "wrong_assignment_fraction", "right_box_fraction",
            "merged_box_fraction")
            if result.get(k) is not None)
            + f" integrity_resets={result['counts']['integrity_resets']}")
        for name, m in (result.get("registration") or {}).items():
            print(f"registration {name:5s} " + " ".join(f"{k}={_fmt(m[k]) if 'latency' in k else m[k]}"
                                                       for k in m))
        print(f"wrote {args.output_dir}")

    return cli.run(PROG, body)


def _ratio(numerator: float | None, denominator: float | None) -> float | None:
    return None if numerator is None or not denominator else numerator / denominator


def _fmt(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.3f}"


if __name__ == "__main__":
    sys.exit(main())
