"""Benchmark: closed-form IK, Drake IK, collision checks and clearance (issue 3).

Run:  python benchmarks/bench_kinematics_collision.py [--scenario NAME] [--seed S]

Prints a Markdown table of per-call medians with the baseline each is
measured against in the same process:

- closed-form IK (all branches, world frame, tool frame "tcp") against the
  bare ``ur_analytic_ik.ur5e.inverse_kinematics`` call it wraps;
- collision check per configuration, single calls and ``in_collision_batch``,
  against Drake's ``SceneGraphCollisionChecker.CheckConfigCollisionFree``;
- clearance (robot to scene, 0.25 m influence) against
  ``SceneGraphCollisionChecker.CalcRobotClearance`` (robot-robot pairs too);
- Drake IK per pose with SNOPT and NLopt, without and with a 1 cm
  clearance constraint, seeded 0.05 rad (sd) from a solution.

Targets (issue 3): all-branch IK < 50 us per pose, collision check < 20 us
per configuration.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def _per_call(fn, items) -> list[float]:
    out = []
    for x in items:
        t = time.perf_counter()
        fn(x)
        out.append(time.perf_counter() - t)
    return out


def _us(seconds: float) -> str:
    return f"{seconds * 1e6:,.1f} us" if seconds < 1e-3 else f"{seconds * 1e3:,.2f} ms"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="lfdia_validation")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n", type=int, default=5000, help="configurations for IK and collision timing")
    parser.add_argument("--n-drake-ik", type=int, default=40)
    args = parser.parse_args(argv)

    from pydrake.planning import RobotDiagramBuilder, SceneGraphCollisionChecker
    from ur_analytic_ik import ur5e

    from lfdia_drake.robot import kinematics as K
    from lfdia_drake.robot.collision import CollisionModel
    from lfdia_drake.robot.scenario import add_scenario_models, load_builtin_scenario, set_default_state

    scenario = load_builtin_scenario(args.scenario)
    model = CollisionModel(scenario)
    kin = model.kinematics
    rng = np.random.default_rng(args.seed)
    Q = rng.uniform(-np.pi, np.pi, size=(args.n, 6))
    poses = [kin.fk(q, "tcp") for q in Q]
    mats = [X.GetAsMatrix4() for X in poses]
    X_BF = [np.ascontiguousarray(m) for m in K.dh_forward_kinematics(Q)]

    rows = []

    # closed-form IK
    ik = statistics.median(_per_call(lambda M: kin.ik(M, "tcp"), mats))
    raw = statistics.median(_per_call(lambda M: ur5e.inverse_kinematics(M), X_BF))
    branches = np.mean([len(kin.ik(M, "tcp")) for M in mats[:500]])
    rows.append(("closed-form IK, all branches, per pose", ik, f"ur_analytic_ik call {_us(raw)}", ik / raw, 50e-6,
                 f"{branches:.2f} branches/pose"))

    # the Drake checker as baseline
    builder = RobotDiagramBuilder(time_step=0.0)
    inst = add_scenario_models(scenario, builder.plant(), builder.parser())
    builder.plant().Finalize()
    set_default_state(scenario, builder.plant(), inst)
    checker = SceneGraphCollisionChecker(model=builder.Build(), robot_model_instances=[inst.robot, inst.gripper],
                                         edge_step_size=0.05, env_collision_padding=0.0, self_collision_padding=0.0)
    full = checker.plant().GetDefaultPositions()
    full_Q = np.repeat(full[None, :], len(Q), axis=0)
    full_Q[:, model.arm_position_indices] = Q
    # (the checker does not know the run-time obstacle: compare on the same
    # static scene by removing it from ours for the comparison)
    removed = [model.remove_dynamic_object(n) for n in model.dynamic_objects]
    single = statistics.median(_per_call(model.in_collision, Q))
    base = statistics.median(_per_call(checker.CheckConfigCollisionFree, full_Q[:1000]))
    t = time.perf_counter()
    hits = model.in_collision_batch(Q)
    batch = (time.perf_counter() - t) / len(Q)
    agree = np.mean(hits[:1000] == np.array([not checker.CheckConfigCollisionFree(q) for q in full_Q[:1000]]))
    rows.append(("collision check, single call", single, f"SceneGraphCollisionChecker {_us(base)}", single / base,
                 20e-6, f"{hits.mean():.0%} in collision; agreement {agree:.1%}"))
    rows.append(("collision check, batch (per configuration)", batch, f"SceneGraphCollisionChecker {_us(base)}",
                 batch / base, 20e-6, f"{len(Q)} configurations"))
    clear = statistics.median(_per_call(model.clearance, Q[:2000]))
    clear_self = statistics.median(_per_call(lambda q: model.clearance(q, include_self=True), Q[:2000]))
    base_c = statistics.median(_per_call(lambda q: checker.CalcRobotClearance(q, 0.25), full_Q[:1000]))
    rows.append(("clearance, robot to scene (0.25 m)", clear, f"CalcRobotClearance {_us(base_c)}", clear / base_c,
                 None, f"with self pairs {_us(clear_self)}"))
    for obj in removed:
        model.add_dynamic_object(obj)

    # Drake IK from seeds near a collision-free solution
    free = [q for q in Q if not model.in_collision(q) and model.clearance(q, include_self=True) > 0.02]
    free = free[: args.n_drake_ik]
    for solver in ("snopt", "nlopt"):
        for md in (None, 0.01):
            times, ok = [], 0
            for q in free:
                X = kin.fk(q, "tcp")
                seed = q + rng.normal(0.0, 0.05, 6)
                t = time.perf_counter()
                r = kin.solve_ik(X, frame="tcp", q_seed=seed, min_distance=md, solver=solver)
                times.append(time.perf_counter() - t)
                ok += r.success
            label = f"Drake IK per pose, {solver}" + (", clearance 1 cm" if md else "")
            rows.append((label, statistics.median(times), "-", None, None, f"success {ok}/{len(free)}"))

    print(f"Scenario `{args.scenario}`, seed {args.seed}, {len(Q)} random configurations in (-pi, pi]^6.\n")
    print("| query | median | baseline (same process) | ratio to baseline | target | ratio to target | notes |")
    print("|---|---|---|---|---|---|---|")
    for name, value, baseline, ratio, target, note in rows:
        r = "-" if ratio is None else f"{ratio:.2f}"
        tg = "-" if target is None else f"< {_us(target)}"
        rt = "-" if target is None else f"{value / target:.2f}"
        print(f"| {name} | {_us(value)} | {baseline} | {r} | {tg} | {rt} | {note} |")


if __name__ == "__main__":
    main()
