"""Imitation error vs movement_primitives' CartesianDMP on a hand-written demonstration.

Run: ``python benchmarks/bench_imitation_vs_mp.py``. The demonstration is
tests/handwritten_demo.py (19 s, 100 Hz, pauses, 0.5 mm noise; not from the
project's generator). Prints the RMS position error (mm) of the reproduction
over the demonstration's duration for N = 10 to 200 basis functions: ours
with LWR (the thesis' fit), ours with global least squares (the single-CDMP
default since issue 13), ours with least squares and no rest padding, and
movement_primitives (imitate + open_loop, its defaults).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from movement_primitives.dmp import CartesianDMP

from lfdia_drake.cdmp.model import CartesianDmp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.handwritten_demo import handwritten_demo  # noqa: E402


def _rms_mm(a, b):
    return 1e3 * float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


def main():
    t, p, q = handwritten_demo()
    print("| N | ours, LWR | ours, least squares | ours, lstsq without rest padding | movement_primitives |")
    print("|---|---|---|---|---|")
    for n in (10, 20, 50, 100, 200):
        row = []
        for kw in ({"weights_method": "lwr"}, {"weights_method": "lstsq"},
                   {"weights_method": "lstsq", "rest_padding": 0.0}):
            d = CartesianDmp.fit(t, p, q, n_basis=n, stiffness=100.0, **kw)
            row.append(_rms_mm(d.rollout(dt=0.01).positions[: len(t)], p))
        mp = CartesianDMP(execution_time=t[-1], dt=0.01, n_weights_per_dim=n, int_dt=0.001)
        mp.imitate(t, np.hstack([p, q]))
        row.append(_rms_mm(mp.open_loop()[1][: len(t), :3], p))
        print(f"| {n} | " + " | ".join(f"{x:.1f}" for x in row) + " |")


if __name__ == "__main__":
    main()
