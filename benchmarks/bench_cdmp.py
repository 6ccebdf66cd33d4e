"""CDMP fit and rollout speed, side by side with movement-primitives.

Run: ``python benchmarks/bench_cdmp.py`` (needs ``pip install -e '.[bench]'``).
Prints a Markdown table; figures go to docs/benchmarks.md by hand.

Measured on the shipped 30.48 s, 100 Hz demonstration (device body):
- fit time for N = 10 and N = 200 (thesis: +36 % for 200);
- rollout real-time factor (simulated time / wall time) at 100 Hz output
  for our NumPy RK4 and Euler paths, the Drake Simulator path, and
  movement-primitives' CartesianDMP (imitate + open_loop, its defaults);
- imitation RMS position error of each.
"""

from __future__ import annotations

import platform
import statistics
import time

import numpy as np

from lfdia_drake.cdmp import CartesianDmp
from lfdia_drake.data import example_path
from lfdia_drake.demonstration.csv_format import read_demonstration
from lfdia_drake.diagrams.cdmp_diagram import simulate_cdmp
from lfdia_drake.cdmp.single import imitation_errors


def timed(fn, repeats):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def rms_position(t_ref, p_ref, t, p):
    p_i = np.stack([np.interp(t_ref, t, p[:, j]) for j in range(3)], axis=1)
    return float(np.sqrt(np.mean(np.sum((p_i - p_ref) ** 2, axis=1))))


def movement_primitives_row(t, p, q, n_basis, repeats):
    from movement_primitives.dmp import CartesianDMP

    Y = np.hstack([p, q])
    T = t - t[0]

    def fit():
        dmp = CartesianDMP(execution_time=T[-1], dt=0.01, n_weights_per_dim=n_basis)
        dmp.imitate(T, Y)
        return dmp

    fit_s, dmp = timed(fit, repeats)
    dmp.configure(start_y=Y[0], goal_y=Y[-1])
    roll_s, (tr, yr) = timed(dmp.open_loop, repeats)
    return fit_s, roll_s, rms_position(T, p, tr, yr[:, :3])


def main(repeats: int = 5) -> None:
    demo = read_demonstration(example_path("pick_and_place.csv"))
    t, p, q = demo.t, demo.device.positions, demo.device.quaternions
    duration = float(t[-1] - t[0])
    rows = []
    fits = {}
    for n in (10, 200):
        fit_s, dmp = timed(lambda: CartesianDmp.fit(t, p, q, n_basis=n, stiffness=100), repeats)
        fits[n] = fit_s
        err = imitation_errors(dmp, t, p, q)["rms_position_m"]
        rk4_s, _ = timed(lambda: dmp.rollout(dt=0.01), repeats)
        eul_s, _ = timed(lambda: dmp.rollout(dt=0.01, method="euler"), repeats)
        zero = (np.zeros(6), np.zeros(6))
        cpl_s, _ = timed(lambda: dmp.rollout(dt=0.01, coupling=lambda s: zero), 1)
        sim_s, _ = timed(lambda: simulate_cdmp(dmp, dt=0.01, accuracy=1e-6), 1)
        mp_fit, mp_roll, mp_err = movement_primitives_row(t, p, q, n, repeats)
        rows.append((n, fit_s, err, rk4_s, eul_s, cpl_s, sim_s, mp_fit, mp_roll, mp_err))

    print(f"machine: {platform.machine()}, {platform.python_implementation()} {platform.python_version()}, "
          f"demo {duration:.2f} s at 100 Hz ({len(t)} samples), median of {repeats}")
    print()
    print("| N | fit (ms) | imitation RMS (mm) | RK4 rollout (ms) / RTF | Euler (ms) / RTF "
          "| RK4 + empty coupling callback (ms) / RTF | Drake Simulator (s) / RTF "
          "| movement-primitives fit (ms) | mp open_loop (ms) / RTF | mp RMS (mm) | our RK4 speed-up vs mp |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for n, fit_s, err, rk4_s, eul_s, cpl_s, sim_s, mp_fit, mp_roll, mp_err in rows:
        print(f"| {n} | {fit_s * 1e3:.1f} | {err * 1e3:.2f} | {rk4_s * 1e3:.1f} / {duration / rk4_s:.0f}x "
              f"| {eul_s * 1e3:.1f} / {duration / eul_s:.0f}x | {cpl_s * 1e3:.0f} / {duration / cpl_s:.0f}x "
              f"| {sim_s:.2f} / {duration / sim_s:.1f}x | {mp_fit * 1e3:.1f} | {mp_roll * 1e3:.0f} / "
              f"{duration / mp_roll:.0f}x | {mp_err * 1e3:.2f} | {mp_roll / rk4_s:.1f}x |")
    print()
    print(f"fit time ratio N=200 / N=10: {fits[200] / fits[10]:.2f} (thesis: 1.36)")


if __name__ == "__main__":
    main()
