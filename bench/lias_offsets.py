"""Check the LIAS-CUHKSZ planar tags' ground truth against their ranges (runs "fast" and "mid").

The motion capture (centre + quaternion, ~125 Hz) is interpolated (linear / Slerp) to every UWB
epoch, the tag is placed at centre + R(q) @ offset, and residual = range - |tag - anchor|.
Prints Markdown tables:
1. per run and tag: residual std after removing per-anchor means, the range of those means (the
   per-anchor biases), and the RMS horizontal gap to the corrected truth, for the truth that
   lias_to_bag.py wrote before its fix (quaternion read (x, y, z, w), README offset) and for the
   corrected one it writes now (README order (w, x, y, z), offset as (x, -y, -z): the rigid
   body's z axis points down);
2. residual std for each quaternion order and offset sign variant (biases removed);
3. a least-squares fit (soft_l1) of the body-frame offset plus one bias per anchor, per order;
4. per anchor, corrected truth: bias, robust spread, tails (p99 - median vs median - p1, a large
   positive tail is NLOS-like), and the amplitude of the residual's first harmonic in the anchor's
   bearing seen from the trolley (a lever-arm error or antenna pattern follows the heading).
Usage: cd bench && ../.venv/bin/python lias_offsets.py
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation, Slerp

sys.path.insert(0, str(Path(__file__).resolve().parent))
from lias_to_bag import ANCHORS, DATA, TAG_OFFSETS, _rows, _seconds  # noqa: E402

A = np.array(ANCHORS)
RUNS = ("fast", "mid")
VARIANTS = {"x,y,z": (1, 1, 1), "-x,y,z": (-1, 1, 1), "x,-y,z": (1, -1, 1), "-x,-y,z": (-1, -1, 1),
            "x,-y,-z": (1, -1, -1)}


def load(run: str):
    """UWB stamps, ranges (epoch, anchor, tag; NaN where empty) and the interpolated mocap pose
    for each quaternion order."""
    mc = _rows(DATA / f"motion_capture_dynamic_exp_{run}.csv")
    t, keep = np.unique([_seconds(r[0]) for r in mc], return_index=True)
    p = np.array([[float(v) for v in mc[i][1:4]] for i in keep])
    q = np.array([[float(v) for v in mc[i][4:8]] for i in keep])
    uwb = _rows(DATA / f"UWB_dynamic_exp_{run}.csv")
    stamps = np.array([_seconds(r[0]) for r in uwb])
    ranges = np.array([[float(c) if c else np.nan for c in r[1:25]] for r in uwb]).reshape(-1, 8, 3)
    centre = np.column_stack([np.interp(stamps, t, p[:, k]) for k in range(3)])
    rot = {"xyzw": Slerp(t, Rotation.from_quat(q))(stamps),
           "wxyz": Slerp(t, Rotation.from_quat(q[:, [1, 2, 3, 0]]))(stamps)}
    return centre, rot, ranges


def tag_xyz(centre, rot, offset):
    return centre + rot.apply(offset)


def residuals(centre, rot, ranges, offset):
    return ranges - np.linalg.norm(tag_xyz(centre, rot, offset)[:, None] - A[None], axis=2)


def debiased(res):
    bias = np.nanmean(res, axis=0)
    return res - bias, bias


def fit(centre, rot, ranges, start):
    """Body-frame offset (3) + per-anchor bias (8), soft_l1; returns (offset, biases, std)."""
    mask = ~np.isnan(ranges)

    def fun(x):
        return (residuals(centre, rot, ranges, x[:3]) - x[3:])[mask]

    sol = least_squares(fun, np.r_[start, np.zeros(8)], loss="soft_l1", f_scale=0.1)
    return sol.x[:3], sol.x[3:], float(np.std(fun(sol.x)))


def harmonic(res, centre, rot):
    """Amplitude (m) of a cos/sin fit of the debiased residual in the body-frame bearing of the
    anchor, pooled over anchors."""
    inv = rot.inv()
    bearing = np.column_stack([np.arctan2(*inv.apply(a - centre)[:, 1::-1].T) for a in A])
    ok = ~np.isnan(res)
    design = np.column_stack([np.cos(bearing[ok]), np.sin(bearing[ok])])
    coef = np.linalg.lstsq(design, res[ok], rcond=None)[0]
    return float(np.hypot(*coef))


def fmt(v):
    return "(" + ", ".join(f"{x:+.3f}" for x in v) + ")"


def main() -> int:
    data = {run: load(run) for run in RUNS}
    corrected = [np.array(o) * VARIANTS["x,-y,-z"] for o in TAG_OFFSETS]
    print("## 1. Current truth (xyzw, README offset) vs corrected (wxyz, offset (x, -y, -z))\n")
    print("| run | tag | std now | biases now | std corrected | biases corrected | "
          "RMS truth gap (m) | 1st harmonic now / corrected (m) |")
    print("|---|---|---|---|---|---|---|---|")
    for run, (centre, rot, ranges) in data.items():
        for tag in range(3):
            r = ranges[:, :, tag]
            now, b_now = debiased(residuals(centre, rot["xyzw"], r, TAG_OFFSETS[tag]))
            new, b_new = debiased(residuals(centre, rot["wxyz"], r, corrected[tag]))
            gap = (tag_xyz(centre, rot["xyzw"], TAG_OFFSETS[tag]) -
                   tag_xyz(centre, rot["wxyz"], corrected[tag]))[:, :2]
            h_now = harmonic(now, centre, rot["wxyz"])
            h_new = harmonic(new, centre, rot["wxyz"])
            print(f"| {run} | {tag} | {np.nanstd(now):.3f} | {b_now.min():+.2f}..{b_now.max():+.2f} | "
                  f"{np.nanstd(new):.3f} | {b_new.min():+.2f}..{b_new.max():+.2f} | "
                  f"{np.sqrt(np.mean(np.sum(gap**2, 1))):.3f} | {h_now:.3f} / {h_new:.3f} |")
    print("\n## 2. Residual std (biases removed) per quaternion order and offset sign\n")
    print("| run | tag | order | " + " | ".join(VARIANTS) + " | zero offset |")
    print("|---|---|---|" + "---|" * (len(VARIANTS) + 1))
    for run, (centre, rot, ranges) in data.items():
        for tag in range(3):
            for order in ("xyzw", "wxyz"):
                stds = [np.nanstd(debiased(residuals(centre, rot[order], ranges[:, :, tag],
                                                      np.array(TAG_OFFSETS[tag]) * s))[0])
                        for s in list(VARIANTS.values()) + [(0, 0, 0)]]
                print(f"| {run} | {tag} | {order} | " + " | ".join(f"{s:.3f}" for s in stds) + " |")
    print("\n## 3. Fitted body-frame offset + 8 biases (soft_l1)\n")
    print("| run | tag | order | README offset (in that frame) | fitted offset | biases | std after fit |")
    print("|---|---|---|---|---|---|---|")
    for run, (centre, rot, ranges) in data.items():
        for tag in range(3):
            for order, ref in (("xyzw", np.array(TAG_OFFSETS[tag])), ("wxyz", corrected[tag])):
                off, bias, std = fit(centre, rot[order], ranges[:, :, tag], ref)
                print(f"| {run} | {tag} | {order} | {fmt(ref)} | {fmt(off)} | "
                      f"{bias.min():+.2f}..{bias.max():+.2f} | {std:.3f} |")
    print("\n## 4. Per anchor, corrected truth: bias / robust sigma / p99-med / med-p1 (m)\n")
    print("| run | tag | " + " | ".join(f"a{i}" for i in range(8)) + " |")
    print("|---|---|" + "---|" * 8)
    for run, (centre, rot, ranges) in data.items():
        for tag in range(3):
            res = residuals(centre, rot["wxyz"], ranges[:, :, tag], corrected[tag])
            cells = []
            for a in range(8):
                v = res[:, a][~np.isnan(res[:, a])]
                med = np.median(v)
                mad = 1.4826 * np.median(np.abs(v - med))
                cells.append(f"{np.mean(v):+.2f}/{mad:.2f}/{np.percentile(v, 99) - med:.2f}/"
                             f"{med - np.percentile(v, 1):.2f}")
            print(f"| {run} | {tag} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
