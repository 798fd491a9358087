"""Real-data accuracy: WSN-only filter on the LIAS-CUHKSZ planar UWB set against motion capture.

Default settings (range errors learned online) beside a white-noise range model and the per-anchor
biases; the learned biases are printed next to the mean of range minus motion-capture distance
per anchor, computed offline as a check (never an input). Prints one Markdown section; says so
and prints nothing else when ../shared/data is absent.
"""
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import yaml

from lias_to_bag import ANCHORS, DATA, _rows, _seconds, convert, tag_truth

SETTINGS = {
    "default (learned: common bias, correlated errors, noise)": {},
    "per-anchor biases": {"bias": "per_anchor", "bias_sigma": 0.3},
    "white noise (range_errors off)": {"bias": "none", "correlated_sigma": 0.0, "noise_window": 0,
                                       "excess_huber_k": 0.0},
}


def offline_biases(run: str, tag: int = 0) -> np.ndarray:
    """Mean of range minus motion-capture distance per anchor, m (a check, not an input)."""
    truth = np.array(tag_truth(run, tag))
    rows = _rows(DATA / f"UWB_dynamic_exp_{run}.csv")
    t = np.array([_seconds(r[0]) for r in rows])
    tag_xyz = np.stack([np.interp(t, truth[:, 0], truth[:, k]) for k in (1, 2, 3)], axis=1)
    means = []
    for anchor, xyz in enumerate(ANCHORS):
        cells = [r[1 + 3 * anchor + tag] for r in rows]
        ok = np.array([bool(c) for c in cells])
        measured = np.array([float(c) for c in cells if c])
        means.append(np.mean(measured - np.linalg.norm(tag_xyz[ok] - xyz, axis=1)))
    return np.array(means)


def evaluate(bag: Path, params: Path, settings: dict, out: Path) -> dict:
    doc = yaml.safe_load(params.read_text())
    doc["fusion_node"]["ros__parameters"]["range_errors"] = settings
    custom = out.with_suffix(".yaml")
    custom.write_text(yaml.safe_dump(doc))
    subprocess.run([sys.executable, "-m", "wsn_fusion_ros.evaluate", str(bag), "--params-file",
                    str(custom), "--output-dir", str(out)], check=True, capture_output=True)
    return json.loads((out / "metrics.json").read_text())


def main() -> None:
    print("## Real UWB data: LIAS-CUHKSZ planar set, ranges only\n")
    if not DATA.is_dir():
        print(f"skipped: {DATA} not present")
        return
    print("| run | range model | ranges | WSN-only RMSE x / y / 2D [m] | mean sigma x / y [m] | "
          "NEES (2 dof) |\n|---|---|---|---|---|---|")
    learned = {}
    with tempfile.TemporaryDirectory() as tmp:
        for run in ("fast", "mid"):
            bag = Path(tmp) / f"lias_{run}"
            params = convert(run, 0, bag)
            for index, (name, settings) in enumerate(SETTINGS.items()):
                m = evaluate(bag, params, settings, Path(tmp) / f"out_{run}_{index}")
                w, c = m["wsn"], m["counts"]
                print(f"| {run} | {name} | {c['ranges']} | {w['rmse_x']:.3f} / {w['rmse_y']:.3f} "
                      f"/ **{w['rmse_2d']:.3f}** | {w['sigma_x_mean']:.3f} / "
                      f"{w['sigma_y_mean']:.3f} | **{w['nees_mean']:.1f}** |")
                learned[run, index] = m["range_errors"]["tag_0"]["wsn"]
    print("\nLearned at the end of the run (radio-only filter) against the offline check, per "
          "anchor, m:\n\n| run | anchor | offline mean of range - mocap distance | learned common "
          "bias (default) | learned per-anchor bias | learned white noise sigma |\n"
          "|---|---|---|---|---|---|")
    for run in ("fast", "mid"):
        offline = offline_biases(run)
        for anchor in range(len(ANCHORS)):
            name = f"anchor_{anchor}"
            common, per_anchor = learned[run, 0][name], learned[run, 1][name]
            print(f"| {run} | {anchor} | {offline[anchor]:+.3f} | {common['bias_m']:+.3f} ± "
                  f"{common['bias_sigma_m']:.3f} | {per_anchor['bias_m']:+.3f} ± "
                  f"{per_anchor['bias_sigma_m']:.3f} | {common['noise_sigma_m']:.3f} |")
        print(f"| {run} | mean | {offline.mean():+.3f} | | | |")
    print("\nCommand: `python bench/bench_lias.py` (or `python bench/lias_to_bag.py --run fast "
          "/tmp/lias && evaluate /tmp/lias --params-file /tmp/lias.yaml --output-dir "
          "/tmp/lias_out`: default settings; `metrics.json` `range_errors` has what was "
          "learned). The white-noise row (`range_errors` off) is over-confident (NEES far "
          "above 2) because the ranges carry biases and errors correlated over seconds. The "
          "learned white noise sits at its floor (`range_errors.min_sigma`, 0.1 m): from one "
          "range to the next these ranges vary by a few cm; what moves the position is the "
          "correlated part, which the states carry.")


if __name__ == "__main__":
    main()
