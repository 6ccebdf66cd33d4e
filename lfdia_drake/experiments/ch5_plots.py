"""Figures of the Chapter 5 experiments (like thesis Fig. 5.7 to 5.9), Agg to PNG."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from scipy.spatial import ConvexHull

from lfdia_drake.common.plotting import save_figure

_AXES = {"x": 0, "y": 1, "z": 2}
_COLOURS = {"obstacle": "tab:red", "workspace": "tab:gray", "goal": "tab:green", "end_effector": "tab:blue"}


def _finish(fig, path, title: str) -> Path:
    """Title, layout, and the shared atomic save (:func:`lfdia_drake.common.plotting.save_figure`)."""
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def silhouette(shape, plane: str = "xz") -> np.ndarray:
    """Closed outline (k, 2) of a convex shape projected on a coordinate plane."""
    pts = shape.surface_points(40, 80).reshape(-1, 3)[:, [_AXES[plane[0]], _AXES[plane[1]]]]
    hull = ConvexHull(pts)
    v = pts[hull.vertices]
    return np.vstack([v, v[:1]])


def draw_shape(ax, shape, role: str, plane: str, **kw):
    o = silhouette(shape, plane)
    style = dict(color=_COLOURS.get(role, "k"), lw=1.0)
    style.update(kw)
    if role == "workspace":
        ax.plot(o[:, 0], o[:, 1], ls="--", **style)
    else:
        ax.fill(o[:, 0], o[:, 1], alpha=0.25 if role != "end_effector" else 0.12, **style)


def _snapshots(n: int, k: int):
    return np.unique(np.linspace(0, n - 1, k).round().astype(int))


def path_figure(path: Path, panels, scene, ee_world, *, planes=("xz",), title: str = "", n_snap: int = 9) -> Path:
    """Paths with scene shapes and end-effector snapshots.

    ``panels``: list of ``(label, positions (n, 3), quaternions (n, 4))``;
    ``scene``: list of ``(shape, role)``; ``ee_world(p, q)`` the end-effector
    Superquadric at a tool pose. One row per panel, one column per plane.
    """
    fig, axes = plt.subplots(len(panels), len(planes), figsize=(5.0 * len(planes), 3.2 * len(panels)), squeeze=False)
    for row, (label, P, Q) in enumerate(panels):
        for col, plane in enumerate(planes):
            ax = axes[row, col]
            for shape, role in scene:
                draw_shape(ax, shape, role, plane)
            for k in _snapshots(len(P), n_snap):
                draw_shape(ax, ee_world(P[k], Q[k]), "end_effector", plane)
            ax.plot(P[:, _AXES[plane[0]]], P[:, _AXES[plane[1]]], "b-", lw=1.2)
            ax.set_xlabel(f"{plane[0]} (m)")
            ax.set_ylabel(f"{plane[1]} (m)")
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_title(f"{label} ({plane[0]}-{plane[1]})", fontsize=9)
    return _finish(fig, path, title)


def wrench_figure(path: Path, runs, *, marks=(), title: str = "") -> Path:
    """Per-shape coupling terms over time (like Fig. 5.9).

    ``runs``: list of ``(label, t (n,), names, wrenches (n, m, 6))``. Two
    columns: translational and rotational norms; one row per run.
    """
    fig, axes = plt.subplots(len(runs), 2, figsize=(11, 3.0 * len(runs)), squeeze=False, sharex=True)
    for row, (label, t, names, W) in enumerate(runs):
        for col, (part, sl) in enumerate((("translational", slice(0, 3)), ("rotational", slice(3, 6)))):
            ax = axes[row, col]
            for j, name in enumerate(names):
                ax.plot(t, np.linalg.norm(W[:, j, sl], axis=1), lw=1.0, label=name)
            for m in marks:
                ax.axvline(m, color="k", lw=0.5, ls=":")
            ax.set_yscale("symlog", linthresh=1e-2)
            ax.set_title(f"{label}: {part} coupling term norm", fontsize=9)
            ax.set_xlabel("t (s)")
        axes[row, 0].legend(fontsize=7, loc="upper right")
    return _finish(fig, path, title)


def distance_figure(path: Path, t, curves, *, title: str = "") -> Path:
    """Clearance curves over time: ``curves`` is a list of ``(label, values (n,))``."""
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for label, v in curves:
        ax.plot(t, v, lw=1.0, label=label)
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("distance (m)")
    ax.legend(fontsize=7)
    if title:
        ax.set_title(title, fontsize=10)
    return _finish(fig, path, "")
