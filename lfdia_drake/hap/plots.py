"""Plots of R* and the failure classes over the task space (thesis Fig. 3.3b/c and 3.4 style)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lfdia_drake.common.plotting import pyplot, save_figure
from lfdia_drake.hap.map import STATUS_NAMES

#: Colours of Fig. 3.3/3.4: R* green, configuration change amber, collision red, unreachable blue.
STATUS_COLOURS = {0: "#3cb44b", 1: "#4363d8", 2: "#e6194b", 3: "#f58231"}


def _orientation_groups(quaternions):
    q = quaternions * np.where(quaternions[:, :1] < 0, -1.0, 1.0)
    keys, inverse = np.unique(np.round(q, 6), axis=0, return_inverse=True)
    return keys, inverse.ravel()


def plot_map(hap_map, out_dir, *, stem: str = "hap") -> list:
    """One 3-D panel per task-space orientation with every pose coloured by status,
    plus one figure per class over all orientations. Returns the written paths."""
    plt = pyplot()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    p, status = hap_map.positions, hap_map.status
    keys, group = _orientation_groups(hap_map.quaternions)
    axes_of = hap_map.forward_axes
    paths = []
    cols = min(len(keys), 3)
    rows = int(np.ceil(len(keys) / cols))
    fig = plt.figure(figsize=(5.0 * cols, 4.2 * rows))
    for g in range(len(keys)):
        ax = fig.add_subplot(rows, cols, g + 1, projection="3d")
        sel = group == g
        for k, name in STATUS_NAMES.items():
            m = sel & (status == k)
            if m.any():
                ax.scatter(*p[m].T, s=18, c=STATUS_COLOURS[k], label=f"{name} ({int(m.sum())})", depthshade=False)
        a = axes_of[np.flatnonzero(sel)[0]]
        ax.set_title(f"tool z = ({a[0]:+.2f}, {a[1]:+.2f}, {a[2]:+.2f})", fontsize=9)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
        ax.legend(fontsize=7, loc="upper left")
    fig.suptitle(f"HAP map of '{hap_map.scenario_name}': R* {hap_map.r_star_size} of {len(hap_map)} poses")
    paths.append(save_figure(fig, out_dir / f"{stem}_orientations.png"))
    fig = plt.figure(figsize=(16, 4.2))
    for j, (k, name) in enumerate(STATUS_NAMES.items()):
        ax = fig.add_subplot(1, 4, j + 1, projection="3d")
        m = status == k
        ax.scatter(*p.T, s=4, c="#dddddd", depthshade=False)
        if m.any():
            ax.quiver(*p[m].T, *(0.05 * axes_of[m]).T, color=STATUS_COLOURS[k], linewidth=0.8)
        ax.set_title(f"{name}: {int(m.sum())}", fontsize=10)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    paths.append(save_figure(fig, out_dir / f"{stem}_classes.png"))
    return paths
