"""Upper bound of camera association in the crowd scene: the filter fed only the tag's own boxes.

Reads /tmp/crowd_N (bag, .yaml, .identity.csv from `simulate --scenario crowd --seed N --output
/tmp/crowd_N`), keeps each frame's boxes that the identity file gives to the tag, runs the fusion
and prints fused RMSE_2d, WSN-only RMSE_2d and their ratio per seed, then the mean ratio.
Usage: python bench/crowd_oracle.py 1,2,3 [param=value ...]   (e.g. camera.track_confirm_frames=0)
"""
import sys
from pathlib import Path

import numpy as np
import yaml

from wsn_fusion_ros.evaluation import camera_models, load_bag, metrics, run_fusion
from wsn_fusion_ros.params import build_config, load_params_file
from wsn_fusion_ros.sim.identity import read_identity


def oracle_ratio(seed: int, overrides: dict) -> tuple[float, float, int]:
    """(fused RMSE_2d, WSN-only RMSE_2d, camera updates) with only the tag's boxes, m."""
    bag = Path(f"/tmp/crowd_{seed}")
    config = build_config(load_params_file(bag.with_suffix(".yaml")) | overrides,
                          require_camera=False)
    data = load_bag(bag, config.tag_ids)
    identity = read_identity(bag.with_suffix(".identity.csv"))
    tag = config.tag_ids[0]
    data.frames = [(stamp, [b for b in boxes if identity.get((stamp, frame, b.u, b.v)) == tag],
                    frame, None) for stamp, boxes, frame, _ in data.frames]
    series, _ = run_fusion(config, camera_models(config, data.camera_infos), data)
    fused, wsn = (metrics(series[tag][f], data.truth[tag])["rmse_2d"] for f in ("fused", "wsn"))
    return fused, wsn, sum(e.box is not None for e in series[tag]["fused"])


def main() -> None:
    overrides = {k: yaml.safe_load(v) for k, v in (a.split("=", 1) for a in sys.argv[2:])}
    ratios = []
    for seed in map(int, sys.argv[1].split(",")):
        fused, wsn, updates = oracle_ratio(seed, overrides)
        ratios.append(fused / wsn)
        print(f"seed {seed}: fused {fused:.3f} m, WSN-only {wsn:.3f} m, ratio {fused / wsn:.3f}, "
              f"{updates} camera updates", flush=True)
    print(f"mean ratio {np.mean(ratios):.3f}")


if __name__ == "__main__":
    main()
