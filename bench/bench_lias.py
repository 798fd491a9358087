"""Real-data accuracy: WSN-only filter on the LIAS-CUHKSZ planar UWB set against motion capture.

Prints one Markdown section; says so and prints nothing else when ../shared/data is absent.
"""
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from lias_to_bag import DATA, convert

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    print("## Real UWB data: LIAS-CUHKSZ planar set, ranges only\n")
    if not DATA.is_dir():
        print(f"skipped: {DATA} not present")
        return
    print("| run | tag | ranges | WSN-only RMSE x / y / 2D [m] | mean sigma x / y [m] | NEES | "
          "gated ranges |\n|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for run in ("fast", "mid"):
            bag = Path(tmp) / f"lias_{run}"
            params = convert(run, 0, bag)
            out = Path(tmp) / f"out_{run}"
            subprocess.run([sys.executable, "-m", "wsn_fusion_ros.evaluate", str(bag),
                            "--params-file", str(params), "--output-dir", str(out)], check=True,
                           capture_output=True)
            m = json.loads((out / "metrics.json").read_text())
            w, c = m["wsn"], m["counts"]
            print(f"| {run} | 0 | {c['ranges']} | {w['rmse_x']:.3f} / {w['rmse_y']:.3f} / "
                  f"**{w['rmse_2d']:.3f}** | {w['sigma_x_mean']:.3f} / {w['sigma_y_mean']:.3f} | "
                  f"{w['nees_mean']:.1f} | {c['rejected_ranges']} |")
    print("\nCommand: `python bench/lias_to_bag.py --run fast /tmp/lias && evaluate /tmp/lias "
          "--params-file /tmp/lias.yaml --output-dir /tmp/lias_out`. NEES far above 2 says the "
          "filter is over-confident here: the ranges carry per-anchor biases (+0.14 to +0.28 m "
          "against motion capture) that a white-noise range model does not describe.")


if __name__ == "__main__":
    main()
