"""Matplotlib figures written to PNG files.

Library code never chooses a backend (that would switch off inline figures
in notebooks); the ``lfdia`` command selects Agg for itself, and without a
display matplotlib falls back to Agg on its own.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lfdia_drake.common import rotations as rot


def pyplot():
    """``matplotlib.pyplot``, imported on first use (matplotlib is needed only for plots)."""
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path) -> Path:
    """Save and close ``fig``; written to a temp name first, then renamed."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    fig.savefig(tmp, dpi=110, bbox_inches="tight")
    tmp.replace(path)
    pyplot().close(fig)
    return path


def plot_pose_trajectories(series, out_dir, *, stem: str = "pose") -> list:
    """Position and orientation over time, and the 3-D path, of several series.

    ``series``: list of ``(label, t (n,), positions (n,3) m, quaternions (n,4))``.
    Orientation is drawn as the rotation vector relative to the first
    series' first orientation, in degrees. Returns the written paths.
    """
    plt = pyplot()
    out_dir = Path(out_dir)
    q_ref = series[0][3][0]
    fig, axes = plt.subplots(2, 3, figsize=(13, 6), sharex=True)
    for label, t, p, q in series:
        r = np.degrees(rot.orientation_error(q, np.broadcast_to(q_ref, q.shape)))
        for j, name in enumerate("xyz"):
            axes[0, j].plot(t, p[:, j], label=label)
            axes[0, j].set_ylabel(f"{name} (m)")
            axes[1, j].plot(t, r[:, j], label=label)
            axes[1, j].set_ylabel(f"rot_{name} (deg)")
            axes[1, j].set_xlabel("t (s)")
    axes[0, 0].legend()
    fig.suptitle("pose over time (rotation relative to the first sample)")
    paths = [save_figure(fig, out_dir / f"{stem}_time.png")]
    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="3d")
    for label, _, p, _ in series:
        ax.plot(p[:, 0], p[:, 1], p[:, 2], label=label)
        ax.scatter(*p[0], marker="o")
        ax.scatter(*p[-1], marker="x")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.legend()
    paths.append(save_figure(fig, out_dir / f"{stem}_path.png"))
    return paths
