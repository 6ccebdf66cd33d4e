"""How far the radial distance (5.12) is from the exact one, by elongation.

Thesis Section 7.2.3: the radial Euclidean distance "becomes less accurate
for elongated shapes". For convex shapes it is the distance between two
surface points on the centre line, so it is never *smaller* than the exact
minimum distance: it over-estimates the clearance (the field under-reacts),
it is not conservative. Equality holds for spheres. This experiment places
an end-effector sphere at random around obstacles of growing elongation
(ellipsoids and boxes, random orientation) and reports the gap, and how
often the radial distance says "free" while the shapes overlap
(``report.json`` and the plot ``radial_vs_exact.png``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lfdia_drake.common import rotations as rot
from lfdia_drake.common.atomic_io import schema, write_json
from lfdia_drake.fields.radial_distance import EndEffectorShape, RadialDistances
from lfdia_drake.fields.superquadric import Superquadric
from lfdia_drake.fields.exact_distance import signed_distance

NAME = "radial-vs-exact"
ELONGATIONS = (1.0, 2.0, 4.0, 8.0)
ROUNDNESS = {"ellipsoid": (1.0, 1.0), "box": (0.1, 0.1)}


def compare(elongation: float, eps, *, n: int = 100, seed: int = 0, ee_radius: float = 0.05) -> dict:
    """Statistics of radial vs exact distance for one obstacle family.

    The obstacle has radii ``0.05 * (elongation, 1, 1)`` m and roundness
    ``eps``, a random orientation; the end-effector is a sphere of
    ``ee_radius`` whose centre is drawn so that the exact distance lies
    roughly in [-0.02, 0.1] m.
    """
    rng = np.random.default_rng(seed)
    ee = EndEffectorShape.make([ee_radius] * 3, [1.0, 1.0])
    gaps, ratios, false_free, exact_all = [], [], 0, []
    for _ in range(n):
        q = rot.normalize(rng.normal(size=4))
        obs = Superquadric.make(0.05 * np.array([elongation, 1.0, 1.0]), eps, [0.0, 0.0, 0.0], q)
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        reach = obs.radius_along(u) + ee_radius
        p = u * (reach + rng.uniform(-0.02, 0.1))
        radial = RadialDistances(ee, [obs], ["obstacle"]).evaluate(p, np.eye(3), with_gradient=False)[0][0]
        exact = signed_distance(ee.in_world(p, [1.0, 0.0, 0.0, 0.0]), obs).distance
        exact_all.append(exact)
        if exact > 0.0:
            gaps.append(radial - exact)
            ratios.append(exact / radial if radial > 0 else 0.0)
        elif radial > 0.0:
            false_free += 1
    gaps, ratios = np.array(gaps), np.array(ratios)
    return {
        "elongation": float(elongation), "eps": list(map(float, eps)), "samples": n,
        "separated_samples": int(len(gaps)),
        "radial_minus_exact_m": {"median": float(np.median(gaps)), "max": float(gaps.max()),
                                 "min": float(gaps.min())},
        "exact_over_radial": {"median": float(np.median(ratios)), "min": float(ratios.min())},
        "overlapping_but_radial_positive": int(false_free),
        "overlapping_samples": int(np.count_nonzero(np.array(exact_all) <= 0.0)),
    }


def run(out_dir, *, n: int = 100) -> dict:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = [compare(e, eps, n=n, seed=i) for i, e in enumerate(ELONGATIONS) for eps in ROUNDNESS.values()]
    report = {
        "schema": schema("radial-vs-exact-report"),
        "experiment": NAME,
        "finding": "radial >= exact whenever the shapes are separated (never conservative); the gap grows with "
                   "elongation and box-likeness; overlap can go unnoticed while the radial distance is positive",
        "rows": rows,
        "parameters": {"ee_radius_m": 0.05, "obstacle_radii_m": "0.05 * (elongation, 1, 1)",
                       "roundness": ROUNDNESS, "samples_per_row": n},
        "plots": [],
    }
    report["plots"] = [plot_gaps(out_dir / "radial_vs_exact.png", rows).name]
    write_json(out_dir / "report.json", report)
    return report


def plot_gaps(path, rows) -> Path:
    """Left: radial minus exact distance (median, max; mm) against elongation, per obstacle
    family; right: the share of overlapping samples the radial distance calls free."""
    from lfdia_drake.common.plotting import pyplot, save_figure

    plt = pyplot()
    fig, (gap_ax, miss_ax) = plt.subplots(1, 2, figsize=(9.0, 3.4))
    for (family, eps), colour in zip(ROUNDNESS.items(), ("tab:blue", "tab:red")):
        mine = [r for r in rows if tuple(r["eps"]) == tuple(map(float, eps))]
        e = [r["elongation"] for r in mine]
        gap_ax.plot(e, [1e3 * r["radial_minus_exact_m"]["median"] for r in mine], "o-", color=colour,
                    label=f"{family}, median")
        gap_ax.plot(e, [1e3 * r["radial_minus_exact_m"]["max"] for r in mine], "s--", color=colour,
                    label=f"{family}, max")
        share = [100.0 * r["overlapping_but_radial_positive"] / r["overlapping_samples"]
                 if r["overlapping_samples"] else np.nan for r in mine]
        miss_ax.plot(e, share, "o-", color=colour, label=family)
    gap_ax.set(xscale="log", xlabel="elongation a / b", ylabel="radial - exact distance (mm)",
               title="over-estimated clearance (separated samples)")
    miss_ax.set(xscale="log", xlabel="elongation a / b", ylabel="overlaps called free (%)", ylim=(-5, 105),
                title="overlap unnoticed by the radial distance")
    for ax in (gap_ax, miss_ax):
        ax.set_xticks(ELONGATIONS, [f"{x:g}" for x in ELONGATIONS])
        ax.minorticks_off()
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, path)
