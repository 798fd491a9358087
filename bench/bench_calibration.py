"""Camera pose from a tagged walk (issue 28): `calibrate_camera` on every bundled bag with a camera
and on simulated seeds of the crowd and tram_stop scenes, against the pose each params file
gives. Prints one Markdown section.

Usage: python bench/bench_calibration.py [--crowd-seeds N] [--tram-seeds N]
"""
import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from wsn_fusion_ros.calibrate_camera import calibrate_bag, report
from wsn_fusion_ros.params import load_params_file

ROOT = Path(__file__).resolve().parents[1]
BUNDLED = ("crowd", "car", "hallway_away", "hallway_tilted", "hallway_two_cameras")


def errors_in_sigmas(camera: dict, truth: tuple[list, list]) -> tuple[float, float]:
    """The largest position error and the largest angle error over the world axes, each in its
    own sigma (3 or less: the covariance is honest)."""
    position = np.subtract(camera["position"], truth[0]) / camera["sigma_position_m"]
    turn = (Rotation.from_quat(camera["orientation"]) * Rotation.from_quat(truth[1]).inv())
    angles = np.degrees(turn.as_rotvec()) / camera["sigma_angles_deg"]
    return float(np.abs(position).max()), float(np.abs(angles).max())


def rows(site: str, bag: Path, params: Path) -> list[str]:
    """One table row per camera of the bag: the pose's errors, or why it was refused."""
    _, _, outcomes = calibrate_bag(bag, load_params_file(params))
    lines = []
    for name, given, fit, sightings, why in outcomes.values():
        if fit is None:
            lines.append(f"| {site} | {name} | refused: {why.split(': ', 1)[-1]} | | | | | |")
            continue
        camera = report(fit, sightings, given)
        error, sigmas = camera["against_params"], errors_in_sigmas(camera, given)
        lines.append(f"| {site} | {name} | pose | {error['position_m']:.2f} | "
                     f"{error['angle_deg']:.2f} | {sigmas[0]:.1f} / {sigmas[1]:.1f} | "
                     f"{camera['inliers']} | {camera['reprojection_rmse_px']:.1f} |")
    return lines


def simulated(scenario: str, seed: int, tmp: Path) -> tuple[Path, Path]:
    bag = tmp / f"{scenario}_{seed}"
    subprocess.run([sys.executable, "-m", "wsn_fusion_ros.sim.simulate", "--scenario", scenario,
                    "--seed", str(seed), "--output", str(bag)], check=True, capture_output=True)
    return bag, bag.with_suffix(".yaml")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--crowd-seeds", type=int, default=10, help="crowd seeds (default 10)")
    parser.add_argument("--tram-seeds", type=int, default=2, help="tram_stop seeds (default 2)")
    args = parser.parse_args()
    print("## Camera calibration: `calibrate_camera` against the params' pose\n\n"
          "`python bench/bench_calibration.py` (issue 28's bar: 0.2 m and 1°, errors within 3 "
          "sigma). Bundled bags as they are; crowd and tram_stop seeds simulated "
          "(`simulate --scenario S --seed N`). Errors in sigmas: the largest position error and "
          "the largest angle error over the world axes, each over its own sigma.\n\n"
          "| site | camera | result | position error [m] | angle error [°] | errors in sigmas "
          "(position / angle) | frames agreeing | RMSE [px] |\n|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        for name in BUNDLED:
            for line in rows(name, ROOT / "bags" / name, ROOT / "bags" / f"{name}.yaml"):
                print(line, flush=True)
        for scenario, count in (("crowd", args.crowd_seeds), ("tram_stop", args.tram_seeds)):
            for seed in range(1, count + 1):
                bag, params = simulated(scenario, seed, out)
                for line in rows(f"{scenario} seed {seed}", bag, params):
                    print(line, flush=True)


if __name__ == "__main__":
    main()
