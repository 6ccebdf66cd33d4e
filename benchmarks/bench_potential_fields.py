"""Superquadric potential fields: per-step cost, coupled rollouts, baseline loop.

Run: ``python benchmarks/bench_potential_fields.py``. Prints Markdown tables;
figures go to docs/benchmarks.md by hand.

- Wrench evaluation per control step for 1, 10 and 100 shapes: our
  vectorised :class:`PotentialField` vs the baseline, a plain Python loop
  over shapes (one single-shape field per shape, terms summed; the same
  formulas, so the results agree to rounding).
- A full coupled step: one CDMP integration step (the lead's
  ``CartesianDmp.rollout``) plus the coupling with 10 shapes, per step of a
  long rollout. Target: under 100 us (5 % of a 500 Hz RTDE cycle).
- The ch5-exp2 scene (5 shapes, 50 s at dt = 0.01 s): real-time factor of
  the coupled rollout (Euler, RK4, Drake diagram) with ours and with the
  baseline loop, and the largest difference between their paths.
"""

from __future__ import annotations

import os
import platform
import statistics
import time

import numpy as np

from lfdia_drake.common import rotations as rot
from lfdia_drake.cdmp import CartesianDmp
from lfdia_drake.fields.potential_fields import FieldResult, FieldShape, PotentialField, rotation_terms
from lfdia_drake.fields.radial_distance import EndEffectorShape
from lfdia_drake.fields.superquadric import Superquadric


class LoopField:
    """Baseline: the same field as a Python loop over single-shape fields."""

    def __init__(self, field: PotentialField):
        self.parts = [PotentialField(field.end_effector, [s], d_min=field.d_min) for s in field.active]
        self.goal = [s.role == "goal" for s in field.active]

    def evaluate(self, p, R, e_q, dy, tau=None, *, J=None):
        c_vel = np.zeros(6)
        for part, g in zip(self.parts, self.goal):
            if g:
                c_vel += part.evaluate(p, R, e_q, dy, J=J).c_vel
        v = dy if tau is None else dy + c_vel / tau
        c_acc = np.zeros(6)
        for part, g in zip(self.parts, self.goal):
            if not g:
                c_acc += part.evaluate(p, R, e_q, v, J=J).c_acc
        return FieldResult(c_acc, c_vel, None)

    def coupling(self):
        cache = {}

        def couple(state):
            R_goal = cache.setdefault(tuple(state.q_goal), rot.to_rotation_matrix(state.q_goal))
            Rg, J = rotation_terms(state.y[3:])
            res = self.evaluate(state.y[:3] + state.p_goal, Rg @ R_goal, state.y[3:], state.z / state.tau,
                                state.tau, J=J)
            return res.c_acc, res.c_vel

        return couple


def best_of(fn, repeats=5, inner=1):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(inner):
            out = fn()
        times.append((time.perf_counter() - t0) / inner)
    return min(times), statistics.median(times), out


def random_scene(n, rng):
    ee = EndEffectorShape.make([0.05, 0.05, 0.1], [1.0, 1.0], [0.0, 0.0, 0.1])
    shapes = []
    for i in range(n):
        centre = [rng.uniform(0.1, 0.9), rng.uniform(0.25, 1.0) * rng.choice([-1, 1]), rng.uniform(-0.5, 0.5)]
        shapes.append(FieldShape(Superquadric.make(rng.uniform(0.02, 0.06, 3), rng.uniform(0.1, 1.0, 2), centre,
                                                   rot.normalize(rng.normal(size=4)), name=f"o{i}"),
                                 "obstacle", lam=[0.1] * 3 + [1.0] * 3, iota=1.0, eta=1.0))
    return PotentialField(ee, shapes)


def straight_dmp(T=10.0):
    t = np.arange(0.0, T + 1e-9, 0.01)
    s = t / T
    h = 10 * s**3 - 15 * s**4 + 6 * s**5
    P = np.stack([h, 0 * h, 0 * h], axis=1)
    return CartesianDmp.fit(t, P, np.tile([1.0, 0, 0, 0], (len(t), 1)), n_basis=40, stiffness=600.0, alpha_s=7.0)


def table_per_step(rng):
    print("| shapes | ours per evaluation (us) | baseline loop (us) | ours / baseline | max abs difference |")
    print("|---|---|---|---|---|")
    p, e = np.array([0.3, 0.05, 0.0]), np.array([0.05, -0.1, 0.02])
    R = rotation_terms(e)[0]
    dy = np.array([0.1, 0.02, -0.01, 0.05, 0.0, 0.1])
    for n in (1, 10, 100):
        field = random_scene(n, rng)
        loop = LoopField(field)
        ours, _, a = best_of(lambda: field.evaluate(p, R, e, dy, 10.0), inner=2000)
        base, _, b = best_of(lambda: loop.evaluate(p, R, e, dy, 10.0), inner=max(20, 2000 // n))
        diff = float(np.abs(a.c_acc - b.c_acc).max())
        print(f"| {n} | {ours * 1e6:.1f} | {base * 1e6:.1f} | {ours / base:.3f} | {diff:.1e} |")


def table_coupled_step(rng):
    dmp = straight_dmp()
    print("| step | method | us per step (best of 5) | median | share of a 2 ms (500 Hz) cycle | target |")
    print("|---|---|---|---|---|---|")
    n_steps = int(round(15.0 / 0.01))
    for label, field in (("CDMP only (empty coupling callback)", None), ("CDMP + 10 shapes", random_scene(10, rng))):
        for method in ("euler", "rk4"):
            coupling = (lambda s: (np.zeros(6), np.zeros(6))) if field is None else field.coupling()
            best, med, _ = best_of(lambda: dmp.rollout(dt=0.01, duration=15.0, method=method, coupling=coupling))
            us = best / n_steps * 1e6
            target = "< 100 us" if field is not None and method == "euler" else "-"
            print(f"| {label} | {method} | {us:.1f} | {med / n_steps * 1e6:.1f} | {us / 2000 * 100:.1f} % | {target} |")


def table_exp2():
    from lfdia_drake.diagrams.reproduction_coupled import simulate_coupled_cdmp
    from lfdia_drake.experiments.ch5_common import fit_cdmp
    from lfdia_drake.experiments.ch5_tables import EXP2, exp2_demonstration
    from lfdia_drake.robot.scenario import load_builtin_scenario
    from lfdia_drake.fields.scene import build_field

    t, p, q = exp2_demonstration()
    dmp = fit_cdmp(t, p, q, EXP2["cdmp"])
    field = build_field(load_builtin_scenario("ch5_exp2"), EXP2["gains"])
    loop = LoopField(field)
    D = EXP2["rollout_duration_s"]
    print("| ch5-exp2 rollout (5 shapes, 50 s, dt 0.01 s) | ours wall (s) / RTF | baseline loop wall (s) / RTF | "
          "ours / baseline | max path difference (m) |")
    print("|---|---|---|---|---|")
    for method in ("euler", "rk4"):
        a_s, _, a = best_of(lambda: dmp.rollout(dt=0.01, duration=D, method=method, coupling=field.coupling(),
                                                p_goal=EXP2["p_goal"]), repeats=3)
        b_s, _, b = best_of(lambda: dmp.rollout(dt=0.01, duration=D, method=method, coupling=loop.coupling(),
                                                p_goal=EXP2["p_goal"]), repeats=3)
        diff = float(np.abs(a.positions - b.positions).max())
        print(f"| NumPy {method} | {a_s:.2f} / {D / a_s:.0f}x | {b_s:.2f} / {D / b_s:.0f}x | {a_s / b_s:.2f} | {diff:.1e} |")
    t0 = time.perf_counter()
    simulate_coupled_cdmp(dmp, field, dt=0.1, duration=D, p_goal=EXP2["p_goal"], period=0.002)
    d_s = time.perf_counter() - t0
    print(f"| Drake diagram (coupling sampled at 500 Hz, RK3 accuracy 1e-6) | {d_s:.2f} / {D / d_s:.1f}x | - | - | - |")


def main():
    rng = np.random.default_rng(0)
    print(f"machine: {platform.machine()}, {platform.python_version()}, numpy {np.__version__}, "
          f"cores {os.cpu_count()}")
    print()
    table_per_step(rng)
    print()
    table_coupled_step(rng)
    print()
    table_exp2()


if __name__ == "__main__":
    main()
