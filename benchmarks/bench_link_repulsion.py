"""Step cost of the link repulsion (issue 23, item 1): the coupled step with 3 links x 3 obstacles
against today's end-effector-only step, CPU time (the machine is shared).

The end-effector step is what the coupling system evaluates per control
step (``PotentialField.evaluate`` with 3 obstacles); the coupled step adds
``LinkRepulsion.evaluate`` (DH frames and Jacobians, 9 link-obstacle
distances and gradients, the damped J_T^-T, the gated sum). Both at the
same configurations along a reach, radial and exact distances.

    PYTHONPATH=. python benchmarks/bench_link_repulsion.py
"""

from __future__ import annotations

import time

import numpy as np

from lfdia_drake.fields.potential_fields import FieldShape, PotentialField
from lfdia_drake.fields.radial_distance import EndEffectorShape
from lfdia_drake.fields.superquadric import Superquadric
from lfdia_drake.robot.collision import CollisionModel
from lfdia_drake.robot.link_repulsion import LinkObstacle, LinkRepulsion
from lfdia_drake.robot.link_shapes import ArmFrames, ur5e_link_shapes
from lfdia_drake.robot.scenario import load_builtin_scenario


def _cpu_per_call(fn, args, repeats: int = 5) -> float:
    best = np.inf
    for _ in range(repeats):
        t0 = time.process_time()
        for a in args:
            fn(*a)
        best = min(best, (time.process_time() - t0) / len(args))
    return best


def main(n: int = 400) -> None:
    sc = load_builtin_scenario("beam_over_forearm")
    kin = CollisionModel(sc).kinematics
    X_WB, X_FT = np.linalg.inv(kin._X_BW), kin.tool_transform("tcp").GetAsMatrix4()
    frames = ArmFrames(X_WB, X_FT)
    obstacles = [Superquadric.make([0.05, 0.02, 0.02], [0.1, 0.1], [0.25, -0.15, 0.62], name="bar"),
                 Superquadric.make([0.05, 0.05, 0.06], [0.1, 0.1], [0.50, -0.045, 0.06], name="block"),
                 Superquadric.make([0.3, 0.02, 0.2], [0.1, 0.1], [0.2, 0.35, 0.3], name="wall")]
    ee = EndEffectorShape.make([0.06, 0.06, 0.07], [0.3, 0.3], [0, 0, 0.0])
    q0, q1 = np.array([0.3, -1.9, 1.9, -1.6, -1.5, 0.2]), np.array([-0.4, -1.3, 1.6, -1.9, -1.6, -0.6])
    Q = q0 + np.linspace(0, 1, n)[:, None] * (q1 - q0)
    rng = np.random.default_rng(1)
    dy = rng.normal(0, 0.1, (n, 6))
    e_q = rng.normal(0, 0.05, (n, 3))
    tool = [frames.tool(*frames.evaluate(q)) for q in Q]
    rows = []
    for distance in ("radial", "exact"):
        field = PotentialField(ee, [FieldShape(s, "obstacle", lam=np.full(6, 1.0)) for s in obstacles],
                               distance=distance)
        links = LinkRepulsion(ur5e_link_shapes(), [LinkObstacle(s, lam=1.0) for s in obstacles], frames,
                              distance=distance)
        ee_args = [(X[:3, 3], X[:3, :3], e, v, 1.0) for (X, _), e, v in zip(tool, e_q, dy)]
        field.evaluate(*ee_args[0]), links.evaluate(Q[0], e_q[0], dy[0])  # warm up (compiled kernels)
        t_ee = _cpu_per_call(field.evaluate, ee_args)
        t_links = _cpu_per_call(links.evaluate, list(zip(Q, e_q, dy)))
        near = 0
        if distance == "exact":
            from lfdia_drake.fields.link_distances import box_sphere_gaps

            m = links.model
            for q in Q:
                X_WS = links._centres(q)[0]
                gap = box_sphere_gaps(X_WS[:, :3, 3], X_WS[:, :3, :3], m.half, m.p_Wi, m.r_O)[0]
                near += int(np.sum(gap <= m.far_m))
        rows.append((distance, t_ee, t_links, near / len(Q)))
    print("| distance | EE-only step (3 obstacles) | link term (3 links x 3 obstacles) | coupled step | ratio | "
          "GJK pairs per step |")
    print("|---|---|---|---|---|---|")
    for distance, t_ee, t_links, near in rows:
        print(f"| {distance} | {t_ee * 1e6:.0f} us | {t_links * 1e6:.0f} us | {(t_ee + t_links) * 1e6:.0f} us | "
              f"{(t_ee + t_links) / t_ee:.2f}x | {'3 (EE) + %.1f' % near if distance == 'exact' else '-'} |")


if __name__ == "__main__":
    main()
