"""Plots like the paper's Fig. 4b/4c (trajectories) and Fig. 5a/5b (a-posteriori sigma)."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (backend must be chosen first)
import numpy as np  # noqa: E402

from .filter.motion import position, position_covariance  # noqa: E402
from .filter.tracker import Estimate  # noqa: E402

Series = dict[str, Sequence[Estimate]]
STYLE = {"wsn": ("tab:red", "WSN only"), "fused": ("tab:blue", "WSN + camera")}


def trajectory_plot(path: Path, series: Series, truth: Sequence[tuple[float, float, float]],
                    title: str) -> None:
    """Estimated and true trajectories in the floor plane."""
    fig, ax = plt.subplots(figsize=(5, 7), layout="constrained")
    if truth:
        _, tx, ty = zip(*truth)
        ax.plot(tx, ty, "k-", lw=2, label="truth")
    for name, estimates in series.items():
        xy = np.array([position(e.x) for e in estimates])
        colour, label = STYLE[name]
        ax.plot(xy[:, 0], xy[:, 1], color=colour, lw=1, label=label)
    ax.set(xlabel="x [m]", ylabel="y [m]", title=title, aspect="equal")
    fig.legend(loc="outside lower center", ncols=3, fontsize="small")  # off the data
    fig.savefig(path, dpi=110)
    plt.close(fig)


def sigma_plot(path: Path, series: Series, title: str) -> None:
    """A-posteriori standard deviation of x and y over time."""
    fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True, layout="constrained")
    for name, estimates in series.items():
        t0 = estimates[0].stamp
        t = np.array([e.stamp - t0 for e in estimates])
        cov = np.array([position_covariance(e.P) for e in estimates])
        colour, label = STYLE[name]
        for axis, index in zip(axes, (0, 1)):
            axis.plot(t, np.sqrt(cov[:, index, index]), color=colour, lw=1, label=label)
    axes[0].set(ylabel="sigma x [m]", title=title)
    axes[1].set(ylabel="sigma y [m]", xlabel="time [s]")
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside right upper", fontsize="small")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def overlay_plot(path: Path, boxes: np.ndarray, taken: np.ndarray,
                 tracks: dict[str, np.ndarray], title: str) -> None:
    """A camera calibration in the image: every box centre (n, 2), those taken as a tag's (k, 2)
    and each tag's radio track projected with the fitted pose ({tag: (m, 2)}), pixels."""
    fig, ax = plt.subplots(figsize=(7, 5.5), layout="constrained")
    ax.plot(boxes[:, 0], boxes[:, 1], ".", color="0.75", ms=3, label="boxes")
    ax.plot(taken[:, 0], taken[:, 1], ".", color="tab:blue", ms=4, label="taken as the tag's")
    for tag, pixels in tracks.items():
        ax.plot(pixels[:, 0], pixels[:, 1], "-", color="tab:red", lw=1, label=f"{tag}, projected")
    ax.set(xlabel="u [px]", ylabel="v [px]", title=title, aspect="equal")
    ax.invert_yaxis()
    fig.legend(loc="outside lower center", ncols=4, fontsize="small")
    fig.savefig(path, dpi=110)
    plt.close(fig)
