"""Experiment of thesis Section 3.6: naive vs guided demonstration, and a simulated user study.

Scene (``chapter3_post``): the bench and wall of Fig. 3.3a plus a post
(0.12 x 0.12 x 0.8 m) standing right of the UR5e's base at (0.25, -0.05) m.
Without the post the task cannot fail: in the plain wall scene the UR5e's
"normal" arm (shoulder facing the tool) and its "over the head" arm
(shoulder turned about 150 deg, upper arm leaning back) are both
collision-free almost everywhere in the task space, so every tool-down
loop around the wall has a continuous joint path (measured: no pose path
of 500 random ones with >= 1 cm tool clearance needed a configuration
change; the former validation "failed" only because its fingertips
touched the bench).

**Why the naive demonstration forces a configuration change.** The naive
operator (Fig. 3.7) hugs the wall with the tool down, 3 cm above the bench:
from the front right of the wall, round its right end, along its back, round
its left end to the front left (:data:`NAIVE_WAYPOINTS`, flange height
0.28 m, tool clearance >= 3 cm everywhere). In front of the wall's right
part (x 0.40..0.45 m, y -0.25 m) only the normal arm is free (shoulder_pan
about 43 deg): the over-the-head arm's forearm, coming back over the base,
runs into the post. A few centimetres further right (x >= 0.48 m) the
normal arm's upper arm, rising from the shoulder towards the tool, runs
into the post, and only an over-the-head branch is free (shoulder_pan about
-103 deg). The two arms are different IK branches; they meet only where
the wrist centre is on the shoulder's singular column (radius d4 = 0.133 m
about the base axis), far from this path. Round the wall's end (y -0.25 to
-0.40 m) that branch's elbow module then meets the wall and only the other
elbow of the over-the-head arm is free (elbow changes sign): a second
forced change, an elbow flip. So every joint path that follows the
demonstration must jump: :func:`lfdia_drake.robot.lift.continuous_lift`
proves it from all eight closed-form branches at every sample (no
collision-free chain with joint steps <= 0.3 rad at 2-4 mm spacing). The
best local controllers show it: the
nearest-collision-free-IK-branch follower jumps by more than 1 rad there,
Drake's DifferentialIK (no branch choice) drives the normal arm into the
post, where a real controller stops (a halt).

**Guided demonstration.** :class:`lfdia_drake.guidance.operator_model.ViewGuidedOperator`
demonstrates the same route seeing only the guidance view (a
:class:`lfdia_drake.guidance.rendered.HeadlessView` of the map's voxels:
the red boxes for the device's tilt, the fade, the arrow), pivoting and
going round what is red. It is reproduced by the R*-consistent motion
generator (Section 3.5) and checked the same way.

**User study (simulated, Section 3.6.2).** Nine seeded users, each three
unguided and then three guided attempts (after a success the task is
amended, as in the thesis: a new start, goal, height and tilt of the
loop's kind). Unguided attempts are reproduced by the nearest-branch
follower, guided ones by the R* generator; an attempt succeeds when the
reproduction follows the demonstration without a halt, a collision or a
joint step over ``MAX_JOINT_STEP_RAD``. Reported beside the thesis'
figures. The demonstrations are reproduced as recorded (no CDMP in
between: CDMPs reproduce paths to millimetres, Chapter 4, and the failure
studied here is kinematic).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lfdia_drake.common.atomic_io import schema, write_json
from lfdia_drake.common.errors import CheckFailed, GuidanceError
from lfdia_drake.common.plotting import pyplot, save_figure
from lfdia_drake.common.rotations import slerp, to_rigid_transform
from lfdia_drake.demonstration import Demonstration, write_demonstration
from lfdia_drake.demonstration.synthetic.minimum_jerk import min_jerk
from lfdia_drake.guidance.operator_model import REPERTOIRE, ViewGuidedOperator
from lfdia_drake.guidance.rendered import HeadlessView
from lfdia_drake.guidance.voxels import VoxelMap
from lfdia_drake.hap import build_hap_map
from lfdia_drake.hap.motion import TaskSpaceLocator, generate_r_star_motion, naive_cartesian_controller
from lfdia_drake.robot.collision import CollisionModel
from lfdia_drake.robot.kinematics import nearest_equivalent
from lfdia_drake.robot.lift import continuous_lift
from lfdia_drake.robot.motion import MAX_JOINT_STEP_RAD
from lfdia_drake.robot.scenario import load_builtin_scenario

NAME = "ch3-validation"
SCENARIO = "chapter3_post"
RATE_HZ = 50.0
SPEED_M_S = 0.1
DOWN = np.array([0.0, 1.0, 0.0, 0.0])
NAIVE_Z_M = 0.28
#: Naive loop (flange, m, W): front right of the wall, round its right end, along its back, round its left end.
NAIVE_WAYPOINTS = np.array([[0.40, -0.25, NAIVE_Z_M], [0.50, -0.25, NAIVE_Z_M], [0.50, -0.45, NAIVE_Z_M],
                            [0.40, -0.50, NAIVE_Z_M], [-0.45, -0.50, NAIVE_Z_M], [-0.45, -0.25, NAIVE_Z_M],
                            [-0.15, -0.25, NAIVE_Z_M]])
FAITHFUL_DEVIATION_M = 1e-3
#: DifferentialIK counts as halted where it collides or lags the demonstration by more than this, m.
DIFF_IK_HALT_DEVIATION_M = 0.01
LARGE_JUMP_RAD = 1.0
#: Tool clearances beyond this are reported as this, m (the query's range).
TOOL_CLEARANCE_RANGE_M = 0.05
#: Sample rate of the user study's demonstrations, Hz (1 cm apart at 0.1 m/s: joint jumps over
#: MAX_JOINT_STEP_RAD still stand out, a continuous motion moves far less per sample).
STUDY_RATE_HZ = 10.0
USERS, ATTEMPTS_PER_CONDITION = 9, 3
THESIS_USER_STUDY = {
    "attempts": 36, "successful": 13, "successful_near_wall": 7, "failed_configuration_change": 22,
    "failed_out_of_reach": 2, "note": "counts as printed in Section 3.6.2; they add to 37, not 36",
    "users": 9, "users_failed_unguided_within_three": 5, "users_succeeded_first_guided": 6,
}


def _timed_segments(positions, quaternions, rate_hz: float = RATE_HZ):
    """Samples at ``rate_hz`` along consecutive poses, minimum-jerk on each segment."""
    t_all, p_all, q_all, t0 = [0.0], [positions[0]], [quaternions[0]], 0.0
    for a in range(len(positions) - 1):
        length = float(np.linalg.norm(positions[a + 1] - positions[a]))
        angle = float(2 * np.arccos(np.clip(abs(np.dot(quaternions[a], quaternions[a + 1])), 0, 1)))
        duration = max(length / SPEED_M_S, angle / 0.5, 0.4)
        n = max(2, int(round(duration * rate_hz)))
        u = np.arange(1, n + 1) / n
        s = min_jerk(u)
        p_all.extend(positions[a] + s[:, None] * (positions[a + 1] - positions[a]))
        q_all.extend(slerp(quaternions[a], quaternions[a + 1], s))
        t_all.extend(t0 + u * duration)
        t0 += duration
    return np.array(t_all), np.array(p_all), np.array(q_all)


def naive_demonstration(waypoints=NAIVE_WAYPOINTS, orientation=DOWN, rate_hz: float = RATE_HZ):
    """(t s, P m, Q) of the naive operator's loop, one orientation throughout."""
    return _timed_segments(np.asarray(waypoints, float), np.tile(orientation, (len(waypoints), 1)), rate_hz)


def voxel_view(hap_map, scenario) -> HeadlessView:
    """The guidance view of a map, as the operator sees it (the voxels ``lfdia gui`` draws)."""
    return HeadlessView(VoxelMap.from_poses(hap_map.positions, hap_map.forward_axes, hap_map.status,
                                            size=scenario.task_space.step))


def guided_demonstration(view, route=NAIVE_WAYPOINTS, orientation=DOWN, operator=None, rate_hz: float = RATE_HZ):
    """(t, P, Q) of the operator model demonstrating ``route`` while looking at ``view``, and its record."""
    demo = (operator or ViewGuidedOperator()).demonstrate(view, route, orientation)
    return _timed_segments(demo.positions, demo.quaternions, rate_hz), demo


# -- reproduction by local controllers ----------------------------------------------------------------

def nearest_branch_follower(model, t, P, Q, *, q_home):
    """The best local controller with the closed-form IK: at each sample the collision-free branch
    nearest (2 pi shifts included) to the previous configuration; the first pose's branch nearest
    ``q_home``. Returns (q (m, 6) rad up to the halt, halt sample or None, halt reason)."""
    kin, q_prev, out = model.kinematics, np.asarray(q_home, float), []
    for i, (p, q) in enumerate(zip(P, Q)):
        branches = kin.ik(to_rigid_transform(p, q), "flange")
        if not len(branches):
            return np.array(out).reshape(-1, 6), i, "out_of_reach"
        shifted = np.array([nearest_equivalent(b, q_prev) for b in branches])
        shifted = shifted[~model.in_collision_batch(shifted)]
        if not len(shifted):
            return np.array(out).reshape(-1, 6), i, "collision"
        q_prev = shifted[np.argmin(np.linalg.norm(shifted - q_prev, axis=1))]
        out.append(q_prev)
    return np.array(out), None, None


def _sweep_deviation(kin, q, P, jumps) -> float:
    """How far the flange leaves the path (m) while the arm moves straight in joint space across each
    step over MAX_JOINT_STEP_RAD (the "poorly reproduced end-effector trajectory" of Fig. 3.7)."""
    worst = 0.0
    for k in np.flatnonzero(jumps > MAX_JOINT_STEP_RAD):
        for u in np.linspace(0.0, 1.0, 21):
            p = kin.fk(q[k] + u * (q[k + 1] - q[k])).translation()
            worst = max(worst, float(np.linalg.norm(p - (P[k] + u * (P[k + 1] - P[k])))))
    return worst


def _jumps(q) -> np.ndarray:
    return np.abs(np.diff(q, axis=0)).max(axis=1) if len(q) > 1 else np.zeros(0)


def _deviation(kin, q, P) -> np.ndarray:
    return np.array([np.linalg.norm(kin.fk(qi).translation() - p) for qi, p in zip(q, P)])


def diff_ik_follower(model, t, P, Q, *, q_start):
    """Drake DifferentialIK from q_start; halted at its first collision or lag > DIFF_IK_HALT_DEVIATION_M."""
    poses = [to_rigid_transform(p, q) for p, q in zip(P, Q)]
    q = naive_cartesian_controller(model.kinematics, t, poses, q_start=q_start, frame="flange")
    coll = model.in_collision_batch(q)
    dev = _deviation(model.kinematics, q, P)
    bad = np.flatnonzero(coll | (dev > DIFF_IK_HALT_DEVIATION_M))
    halt = int(bad[0]) if len(bad) else None
    reason = None if halt is None else ("collision" if coll[halt] else "deviation")
    followed = q if halt is None else q[:halt]
    return {"max_joint_jump_rad": float(_jumps(followed).max(initial=0.0)), "halted": halt is not None,
            "halt_sample": halt, "halt_reason": reason, "max_path_deviation_m": float(dev.max()),
            "collisions": int(coll.sum())}, q


def tool_clearance(model, q) -> float:
    """Signed distance (m) of the tool (the RG6's geometry) to the scene at arm configuration q."""
    pairs = model.closest_pairs(q, max_distance=TOOL_CLEARANCE_RANGE_M)
    return min((d for a, b, d in pairs if a.startswith("rg6::") or b.startswith("rg6::")),
               default=TOOL_CLEARANCE_RANGE_M)


def _min_tool_clearance(model, P, Q) -> float:
    """The tool's clearance along the path (any IK branch puts the tool at the same pose)."""
    out = np.inf
    for p, q in zip(P, Q):
        b = model.kinematics.ik(to_rigid_transform(p, q), "flange")
        if len(b):
            out = min(out, tool_clearance(model, b[0]))
    return float(out)


def _crossed(hap_map, P, Q) -> list:
    voxel = TaskSpaceLocator(hap_map).locate(P, Q)
    return sorted({int(v) for v in voxel if not hap_map.in_r_star[v]})


def evaluate_naive(hap_map, model, t, P, Q, q_home):
    """Report of the naive demonstration: lift analysis, nearest-branch follower, DifferentialIK."""
    lift = continuous_lift(model, P, Q)
    q, halt, reason = nearest_branch_follower(model, t, P, Q, q_home=q_home)
    jumps = _jumps(q)
    crossed = _crossed(hap_map, P, Q)
    diff, q_diff = diff_ik_follower(model, t, P, Q, q_start=q[0] if len(q) else q_home)
    report = {
        "max_joint_jump_rad": float(jumps.max(initial=0.0)), "halted": halt is not None, "halt_sample": halt,
        "halt_reason": reason, "min_tool_clearance_m": _min_tool_clearance(model, P, Q),
        "large_configuration_changes": int(np.sum(jumps > LARGE_JUMP_RAD)),
        "jump_samples": [int(k) for k in np.flatnonzero(jumps > MAX_JOINT_STEP_RAD)],
        "max_path_deviation_during_jumps_m": _sweep_deviation(model.kinematics, q, P, jumps),
        "complement_voxels_crossed": len(crossed),
        "complement_classes": _classes(hap_map, crossed),
        "lift": _lift_report(lift), "diff_ik": diff, "samples": int(len(t)),
    }
    report["reproducible"] = bool(halt is None and jumps.max(initial=0.0) <= MAX_JOINT_STEP_RAD)
    return report, q, q_diff


def evaluate_guided(hap_map, model, t, P, Q):
    """Report of the guided demonstration reproduced by the R* motion generator (Section 3.5)."""
    poses = [to_rigid_transform(p, q) for p, q in zip(P, Q)]
    motion = generate_r_star_motion(hap_map, model.kinematics, t, poses, collision_model=model)
    q = motion.trajectory.q
    jumps = _jumps(q)
    crossed = _crossed(hap_map, P, Q)
    dev = _deviation(model.kinematics, q, P)
    lift = continuous_lift(model, P, Q)
    return {
        "reproducible": bool(motion.reproducible and dev.max() <= FAITHFUL_DEVIATION_M
                             and motion.trajectory.speed_ratio <= 1.0),
        "complement_voxels_crossed": len(crossed), "complement_classes": _classes(hap_map, crossed),
        "max_joint_jump_rad": float(jumps.max(initial=0.0)),
        "large_configuration_changes": int(np.sum(jumps > LARGE_JUMP_RAD)),
        "max_path_deviation_m": float(dev.max()), "collisions": int(motion.collision.sum()),
        "joint_speed_ratio": float(motion.trajectory.speed_ratio),
        "first_sample_outside_r_star": motion.first_outside,
        "min_tool_clearance_m": _min_tool_clearance(model, P, Q), "lift": _lift_report(lift),
        "samples": int(len(t)),
    }, q


def r_star_spread(hap_map) -> dict:
    """Largest joint distance (L-inf, rad, 2 pi wrapped) between R* configurations of neighbouring
    grid poses: same orientation one step apart, and one position in two orientations (a pivot).
    HAP bounds its tree edges by eps; these pairs are what a demonstration through R* also uses."""
    r = np.flatnonzero(hap_map.in_r_star)
    P, C, Qn = hap_map.positions[r], hap_map.configurations[r], hap_map.quaternions[r]
    step = float(np.min(np.linalg.norm(np.diff(np.unique(P[:, 0])))) if len(r) > 1 else 0.0)
    d_pos = np.linalg.norm(P[:, None] - P[None], axis=2)
    same_o = np.abs(Qn @ Qn.T) > 1 - 1e-9
    dq = np.abs((C[:, None] - C[None] + np.pi) % (2 * np.pi) - np.pi).max(axis=2)
    moves = same_o & np.isclose(d_pos, step)
    pivots = ~same_o & (d_pos < 1e-9)
    return {"max_neighbour_config_distance_rad": float(dq[moves].max(initial=0.0)),
            "max_pivot_config_distance_rad": float(dq[pivots].max(initial=0.0)),
            "pivots_over_1_rad": int(np.sum(dq[pivots] > 1.0) // 2)}


def _lift_report(lift) -> dict:
    return {"exists": lift.exists, "forced_changes_at": list(lift.breaks),
            "min_free_branches": int(lift.free_branches.min())}


def _classes(hap_map, crossed) -> dict:
    return {name: sum(1 for v in crossed if hap_map.status[v] == k) for k, name in hap_map.STATUS_NAMES.items() if k}


# -- simulated user study ---------------------------------------------------------------------------

def study_variant(rng):
    """A loop of the validation's kind: start on one side of the wall, round one of its ends, goal on
    the other side; flange height, tool tilt and the hugged end drawn from ``rng``."""
    z = rng.uniform(0.27, 0.40)
    front, back = rng.uniform(-0.27, -0.23), rng.uniform(-0.52, -0.45)
    end = rng.choice([-1.0, 1.0]) * rng.uniform(0.38, 0.52)
    x0, x1 = rng.uniform(-0.1, 0.45) * np.sign(end), rng.uniform(-0.35, 0.35)
    ys = (front, back) if rng.random() < 0.5 else (back, front)
    route = np.array([[x0, ys[0], z], [end, ys[0], z], [end, ys[1], z], [x1, ys[1], z]])
    o = int(rng.choice(len(REPERTOIRE), p=[0.6, 0.1, 0.1, 0.1, 0.1]))
    return route, REPERTOIRE[o]


def _physical_variant(rng, model):
    """A study variant a person can demonstrate: the device keeps 1 cm from the bench and the wall."""
    for _ in range(200):
        route, orientation = study_variant(rng)
        t, P, Q = naive_demonstration(route, orientation, STUDY_RATE_HZ)
        if _min_tool_clearance(model, P, Q) >= 0.01:
            return route, orientation
    raise CheckFailed("user study: 200 drawn variants in a row put the tool within 1 cm of the scene")


def _attempt(hap_map, model, view, q_home, route, orientation, guided):
    """(failure or None, largest joint step rad) of one study attempt."""
    if not guided:
        t, P, Q = naive_demonstration(route, orientation, STUDY_RATE_HZ)
        q, halt, reason = nearest_branch_follower(model, t, P, Q, q_home=q_home)
        jump = float(_jumps(q).max(initial=0.0))
        return reason or ("configuration_change" if jump > MAX_JOINT_STEP_RAD else None), jump
    try:
        (t, P, Q), _ = guided_demonstration(view, route, orientation, rate_hz=STUDY_RATE_HZ)
    except GuidanceError:
        return "no_route_shown", 0.0
    poses = [to_rigid_transform(p, q) for p, q in zip(P, Q)]
    motion = generate_r_star_motion(hap_map, model.kinematics, t, poses, collision_model=model)
    jump = float(_jumps(motion.trajectory.q).max(initial=0.0))
    if motion.reproducible:
        return None, jump
    failure = ("configuration_change" if jump > MAX_JOINT_STEP_RAD
               else "collision" if motion.first_collision is not None else "left_r_star")
    return failure, jump


def user_study(hap_map, model, view, q_home, *, seed: int = 3, users: int = USERS, progress=None) -> dict:
    """Nine seeded users, three unguided then three guided attempts each (see the module docstring)."""
    rng = np.random.default_rng(seed)
    attempts, per_user = [], []
    for u in range(users):
        record = {}
        for guided in (False, True):
            outcomes = []
            for a in range(ATTEMPTS_PER_CONDITION):
                route, orientation = _physical_variant(rng, model)
                failure, jump = _attempt(hap_map, model, view, q_home, route, orientation, guided)
                outcomes.append(failure is None)
                attempts.append({"user": u, "guided": guided, "attempt": a + 1, "success": failure is None,
                                 "failure": failure, "max_joint_jump_rad": jump,
                                 "route": np.round(route, 3).tolist(), "orientation": np.round(orientation, 6).tolist()})
                if progress:
                    progress(len(attempts))
            record["guided" if guided else "unguided"] = outcomes
        per_user.append(record)
    rate = {g: float(np.mean([a["success"] for a in attempts if a["guided"] == g])) for g in (False, True)}
    failures = {}
    for a in attempts:
        if a["failure"]:
            key = f"{'guided' if a['guided'] else 'unguided'}.{a['failure']}"
            failures[key] = failures.get(key, 0) + 1
    return {
        "attempts": len(attempts), "seed": seed, "users": users,
        "success_rate_guided": rate[True], "success_rate_unguided": rate[False],
        "successful": int(sum(a["success"] for a in attempts)), "failures": failures,
        "users_failed_unguided_within_three": int(sum(not any(r["unguided"]) for r in per_user)),
        "users_succeeded_first_guided": int(sum(r["guided"][0] for r in per_user)),
        "thesis": THESIS_USER_STUDY, "attempt_list": attempts,
    }


# -- the experiment ---------------------------------------------------------------------------------

def run(out_dir, *, progress=None) -> dict:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scenario = load_builtin_scenario(SCENARIO)
    hap_map = build_hap_map(scenario)
    model = CollisionModel(scenario)
    view = voxel_view(hap_map, scenario)
    q_home = np.asarray(scenario.initial_position, float)
    t, P, Q = naive_demonstration()
    naive, q_naive, q_diff = evaluate_naive(hap_map, model, t, P, Q, q_home)
    (tg, Pg, Qg), record = guided_demonstration(view)
    guided, q_guided = evaluate_guided(hap_map, model, tg, Pg, Qg)
    guided.update({"pivots": record.pivots, "moved_endpoints": record.moved_endpoints, "looks": record.looks,
                   "waypoints": np.round(record.positions, 4).tolist()})
    write_demonstration(out / "naive_demonstration.csv", Demonstration.from_arrays(t, P, Q))
    write_demonstration(out / "guided_demonstration.csv", Demonstration.from_arrays(tg, Pg, Qg))
    report = {"schema": schema("lfdia-experiment-ch3-validation"), "experiment": NAME, "scenario": SCENARIO,
              "map": {"poses": len(hap_map), "r_star_size": hap_map.r_star_size, **hap_map.counts(),
                      "build_time_s": hap_map.build_time_s, **r_star_spread(hap_map)},
              "naive": naive, "guided": guided,
              "user_study": user_study(hap_map, model, view, q_home, progress=progress)}
    report["plots"] = _plots(out, hap_map, {"naive": (t, P), "guided": (tg, Pg)},
                             {"naive (nearest IK branch)": (t[:len(q_naive)], q_naive), "guided (R* generator)": (tg, q_guided)})
    _save_joints(out / "joints.npz", t_naive=t[:len(q_naive)], q_naive=q_naive, q_naive_diff_ik=q_diff,
                 t_guided=tg, q_guided=q_guided)
    write_json(out / "report.json", report)
    return report


def _save_joints(path, **arrays) -> None:
    """The reproduced joint trajectories (rad, s) as NPZ with a schema version, written atomically."""
    import io

    from lfdia_drake.common.atomic_io import atomic_write_bytes

    buf = io.BytesIO()
    np.savez(buf, schema=np.array("lfdia-ch3-joints/1"), **arrays)
    atomic_write_bytes(path, buf.getvalue())


def _plots(out, hap_map, paths, joints) -> list:
    plt = pyplot()
    down = np.flatnonzero(np.all(np.isclose(np.abs(hap_map.quaternions), DOWN), axis=1))
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    for ax, (name, (t, P)) in zip(axes, paths.items()):
        layer = down[np.isclose(hap_map.positions[down, 2], 0.35)]
        for k, colour in ((0, "#3cb44b"), (1, "#4363d8"), (2, "#e6194b"), (3, "#f58231")):
            m = layer[hap_map.status[layer] == k]
            ax.scatter(hap_map.positions[m, 0], hap_map.positions[m, 1], s=230, marker="s", c=colour, alpha=0.35,
                       label=hap_map.STATUS_NAMES[k])
        ax.add_patch(plt.Rectangle((-0.3, -0.38), 0.6, 0.06, color="0.4"))
        ax.add_patch(plt.Rectangle((0.19, -0.11), 0.12, 0.12, color="0.2"))
        ax.plot(P[:, 0], P[:, 1], "k-", lw=1.5, label=f"{name} demonstration")
        ax.set_title(f"{name}: voxels at z = 0.35 m, tool down")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_aspect("equal")
        ax.legend(fontsize=7, loc="lower left")
    paths_out = [save_figure(fig, out / "ch3_demonstrations.png")]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4))
    for ax, (name, (t, q)) in zip(axes, joints.items()):
        ax.plot(t, q)
        ax.set_title(name)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("q (rad)")
    paths_out.append(save_figure(fig, out / "ch3_joints.png"))
    return [p.name for p in paths_out]
