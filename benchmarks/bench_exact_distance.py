"""Exact superquadric distance: compiled kernels vs the NumPy/SciPy reference, side by side.

Run: ``python benchmarks/bench_exact_distance.py [n_pairs]``. Prints a
Markdown table (median microseconds per query, best of 3 passes, and the
ratios) for random pairs with eps from 0.1 to 2 (the distribution of
tests/test_fast_distance.py), three ways: the NumPy/SciPy reference, the
compiled exhaustive search of the previous kernel (local searches from
the 4 best of 400 directions, ``sphere_search.maximise``) and the
compiled pruned search (the default):

- separated pairs (GJK), cold;
- overlapping pairs (penetration depth), cold (400 start directions);
- containment, cold, and warm (started from the previous pose's normal,
  as path_clearance and the field query it);
- the exact-safety field's certified lower bounds per control step in the
  ch5-exp2 scene (3 obstacles and the workspace).

The first call of the compiled kernels is excluded (numba's JIT; cached on
disk after the first run: about 1 s to load, 15 s to compile).
"""

from __future__ import annotations

import os
import platform
import statistics
import sys
import time

import numpy as np

from lfdia_drake.common import rotations as rot
from lfdia_drake.fields.exact_distance import containment_clearance, signed_distance
from lfdia_drake.fields import exact_distance_fast as F
from lfdia_drake.fields import sphere_search as S
from lfdia_drake.fields.superquadric import Superquadric


def _shape(rng, scale=1.0, spread=0.3):
    return Superquadric.make(rng.uniform(0.05, 0.3, 3) * scale, rng.uniform(0.1, 2.0, 2),
                             rng.normal(size=3) * spread, rot.normalize(rng.normal(size=4)))


def _per_query_us(fn, cases, repeats=3):
    best = []
    for _ in range(repeats):
        times = []
        for c in cases:
            t0 = time.perf_counter()
            fn(*c)
            times.append(time.perf_counter() - t0)
        best.append(statistics.median(times) * 1e6)
    return min(best)


def _exhaustive(mode, A, B, warm=None):
    """The previous kernel's search: 400 directions (warm: the warm start and 20), 4 local searches."""
    a, b = F.packed(A), F.packed(B)
    out = np.empty(12)
    c = B.p_WS - A.p_WS if mode == 0 else A.p_WS - B.p_WS
    if mode == 0:  # GJK first, as there (it fails on these overlapping pairs)
        F.gjk(a, b, c / np.linalg.norm(c), 1e-9, 200, out)
    S.maximise(mode, a, b, F.start_directions(c, 400, warm), 1 if warm is not None and mode == 0 else 4, out)
    return out[0]


def main(n: int = 100) -> None:
    rng = np.random.default_rng(1)
    pairs = [(_shape(rng), _shape(rng)) for _ in range(6 * n)]
    signed_distance(*pairs[0]), containment_clearance(*pairs[0])  # JIT / cache load
    sep = [p for p in pairs if signed_distance(*p).distance > 0][:n]
    ovl = [p for p in pairs if signed_distance(*p).distance <= 0][:n]
    cont = [(_shape(rng, 0.5, 0.1), Superquadric.make(rng.uniform(0.4, 0.8, 3), rng.uniform(0.1, 2.0, 2),
                                                      rng.normal(size=3) * 0.05, rot.normalize(rng.normal(size=4))))
            for _ in range(n)]
    warm = []
    for K, W in cont:  # warm start: the normal of a pose 1 mm and 0.5 deg away
        _, nrm = containment_clearance(K, W)
        K2 = K.moved(p_WS=K.p_WS + rng.normal(size=3) * 1e-3,
                     q_WS=rot.multiply(rot.rotation_vector_to_quaternion(rng.normal(size=3) * 0.005), K.q_WS))
        warm.append((K2, W, nrm))
    rows = [
        ("signed distance, separated (GJK, unchanged)", lambda A, B, b: signed_distance(A, B, backend=b), None, sep),
        ("signed distance, overlapping (cold)", lambda A, B, b: signed_distance(A, B, backend=b),
         lambda A, B: _exhaustive(0, A, B), ovl),
        ("containment clearance (cold)", lambda K, W, b: containment_clearance(K, W, backend=b),
         lambda K, W: _exhaustive(1, K, W), cont),
        ("containment clearance (warm)", lambda K, W, nrm, b: containment_clearance(K, W, warm_start=nrm, backend=b),
         lambda K, W, nrm: _exhaustive(1, K, W, nrm), warm),
    ]
    _exhaustive(0, *ovl[0]), _exhaustive(1, *cont[0])  # JIT / cache load
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load {os.getloadavg()[0]:.1f}; {n} cases per row\n")
    print("| query | reference (us) | previous kernel, 400-direction search (us) | fast, pruned search (us) "
          "| reference / fast | previous / fast |\n|---|---|---|---|---|---|")
    for name, fn, prev_fn, cases in rows:
        ref = _per_query_us(lambda *c: fn(*c, "reference"), cases, repeats=1)
        fast = _per_query_us(lambda *c: fn(*c, "fast"), cases)
        if prev_fn is None:
            print(f"| {name} | {ref:.0f} | | {fast:.1f} | {ref / fast:.0f}x | |")
            continue
        prev = _per_query_us(prev_fn, cases)
        print(f"| {name} | {ref:.0f} | {prev:.1f} | {fast:.1f} | {ref / fast:.0f}x | {prev / fast:.1f}x |")
    _field_step()


def _field_step():
    from lfdia_drake.experiments.ch5_tables import EXP2
    from lfdia_drake.fields.scene import build_field
    from lfdia_drake.robot.scenario import load_builtin_scenario

    sc = load_builtin_scenario("ch5_exp2")
    for distance in ("radial", "exact"):
        field = build_field(sc, EXP2["gains"], goal_attraction="acceleration", distance=distance)
        p, R = np.array([0.5, 0.0, 0.45]), np.eye(3)
        field.model.evaluate(p, R)
        poses = [(p + np.array([0.001 * k, 0.0, 0.0005 * k]), R) for k in range(200)]
        us = _per_query_us(lambda pp, RR: field.model.evaluate(pp, RR), poses)
        print(f"| ch5-exp2 field distances + gradients per step, {distance} | | | {us:.0f} | | |")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 100)
