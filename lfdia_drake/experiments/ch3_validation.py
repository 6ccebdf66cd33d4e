"""Experiment of thesis Section 3.6.1: naive vs guided demonstration around the wall.

Scene of Fig. 3.3a (``chapter3_wall``), the UR5e as reproducing system,
operational space of flange poses pointing down with +-45 deg tilts (the
scenario's task space, 1,400 poses). Two demonstrations of a loop around
the wall, written as demonstration CSVs (body ``device`` = the flange):

* **naive** (Fig. 3.7): hugs the wall front, end and back at 0.25 m flange
  height with the tool pointing down, without seeing the map (the RG6's
  finger tips, 0.25 m below the flange, then skim the bench);
* **guided** (Fig. 3.8): the same start and goal, traced only through R*'s
  voxels (:func:`lfdia_drake.hap.voxel_paths.r_star_voxel_path`, passing
  behind the wall), pivoting the wrist where the map asks for it.

Each is reproduced by the R*-consistent motion generator (Section 3.5,
:func:`lfdia_drake.hap.motion.generate_r_star_motion`) and, for comparison,
by a naive local Cartesian controller (Drake differential IK from the start
configuration). Reported per demonstration: complement voxels crossed,
largest joint jump between samples, deviation of the reproduced flange
path from the demonstration, samples in collision and whether the
reproduction is faithful. The demonstrations are reproduced as recorded
(no CDMP in between: the CDMPs reproduce the path to millimetres, Chapter 4,
and the failure studied here is kinematic).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lfdia_drake.common.atomic_io import schema, write_json
from lfdia_drake.common.plotting import pyplot, save_figure
from lfdia_drake.common.rotations import slerp, to_rigid_transform
from lfdia_drake.demonstration import Demonstration, write_demonstration
from lfdia_drake.demonstration.synthetic.minimum_jerk import min_jerk
from lfdia_drake.hap import build_hap_map
from lfdia_drake.hap.motion import TaskSpaceLocator, generate_r_star_motion, naive_cartesian_controller
from lfdia_drake.hap.voxel_paths import r_star_voxel_path
from lfdia_drake.robot.collision import CollisionModel
from lfdia_drake.robot.motion import MAX_JOINT_STEP_RAD
from lfdia_drake.robot.scenario import load_builtin_scenario

NAME = "ch3-validation"
RATE_HZ = 50.0
SPEED_M_S = 0.1
DOWN = np.array([0.0, 1.0, 0.0, 0.0])
#: Naive loop around the wall (flange, m, W): front, right end, back, left end (Fig. 3.7).
NAIVE_WAYPOINTS = np.array([[0.15, -0.25, 0.25], [0.45, -0.25, 0.25], [0.45, -0.45, 0.25],
                            [-0.45, -0.45, 0.25], [-0.45, -0.25, 0.25], [-0.15, -0.25, 0.25]])
#: The guided operator passes behind the wall's middle on the way (nearest R* voxel to this point).
BEHIND = np.array([0.05, -0.45, 0.25])
FAITHFUL_DEVIATION_M = 1e-3
GUIDED_CLEARANCE_M = 0.02


def _timed_segments(positions, quaternions):
    """Samples at RATE_HZ along consecutive poses, minimum-jerk on each segment."""
    t_all, p_all, q_all, t0 = [0.0], [positions[0]], [quaternions[0]], 0.0
    for a in range(len(positions) - 1):
        length = float(np.linalg.norm(positions[a + 1] - positions[a]))
        angle = float(2 * np.arccos(np.clip(abs(np.dot(quaternions[a], quaternions[a + 1])), 0, 1)))
        duration = max(length / SPEED_M_S, angle / 0.5, 0.4)
        n = max(2, int(round(duration * RATE_HZ)))
        u = np.arange(1, n + 1) / n
        s = min_jerk(u)
        p_all.extend(positions[a] + s[:, None] * (positions[a + 1] - positions[a]))
        q_all.extend(slerp(quaternions[a], quaternions[a + 1], s))
        t_all.extend(t0 + u * duration)
        t0 += duration
    return np.array(t_all), np.array(p_all), np.array(q_all)


def naive_demonstration():
    return _timed_segments(NAIVE_WAYPOINTS, np.tile(DOWN, (len(NAIVE_WAYPOINTS), 1)))


def _nearest_r_star(hap_map, point, where) -> int:
    """The R* pose nearest to ``point`` (m) among ``where``, tool down preferred on ties."""
    r = np.flatnonzero(hap_map.in_r_star & where)
    d = np.linalg.norm(hap_map.positions[r] - point, axis=1) - 1e-6 * np.abs(hap_map.quaternions[r] @ DOWN)
    return int(r[np.argmin(d)])


def guided_demonstration(hap_map, model):
    """Start and goal at the R* voxels nearest to the naive ones, through R* behind the wall.

    The operator keeps off the red voxels and off R*'s voxels whose arm
    configuration comes closer than ``GUIDED_CLEARANCE_M`` to the scene
    (the map is exact only at its voxels; between them the tool sweeps).
    """
    ok = np.zeros(len(hap_map), bool)
    for i in np.flatnonzero(hap_map.in_r_star):
        ok[i] = model.clearance(hap_map.configurations[i], max_distance=GUIDED_CLEARANCE_M) >= GUIDED_CLEARANCE_M
    start = _nearest_r_star(hap_map, NAIVE_WAYPOINTS[0], ok)
    goal = _nearest_r_star(hap_map, NAIVE_WAYPOINTS[-1], ok)
    behind = _nearest_r_star(hap_map, BEHIND, ok & (hap_map.positions[:, 1] < -0.40))
    path = (r_star_voxel_path(hap_map, start, behind, allowed=ok)
            + r_star_voxel_path(hap_map, behind, goal, allowed=ok)[1:])
    return _timed_segments(hap_map.positions[path], hap_map.quaternions[path]), path


def _evaluate(hap_map, model, t, P, Q):
    poses = [to_rigid_transform(p, q) for p, q in zip(P, Q)]
    kin = model.kinematics
    voxel = TaskSpaceLocator(hap_map).locate(P, Q)
    crossed = sorted({int(v) for v in voxel if not hap_map.in_r_star[v]})
    motion = generate_r_star_motion(hap_map, kin, t, poses, collision_model=model)
    q = motion.trajectory.q
    gen = _figures(kin, q, P, model)
    gen["reproducible"] = bool(not crossed and gen["collisions"] == 0 and gen["max_joint_jump_rad"] <= MAX_JOINT_STEP_RAD
                               and motion.trajectory.speed_ratio <= 1.0 and gen["max_path_deviation_m"] <= FAITHFUL_DEVIATION_M)
    gen["joint_speed_ratio"] = motion.trajectory.speed_ratio
    gen["complement_voxels_crossed"] = len(crossed)
    gen["complement_classes"] = {name: sum(1 for v in crossed if hap_map.status[v] == k)
                                 for k, name in hap_map.STATUS_NAMES.items() if k}
    gen["first_sample_outside_r_star"] = motion.first_outside
    q_naive = naive_cartesian_controller(kin, t, poses, q_start=q[0], frame=hap_map.task_space.frame)
    ctrl = _figures(kin, q_naive, P, model)
    ctrl["reproducible"] = bool(ctrl["collisions"] == 0 and ctrl["max_path_deviation_m"] <= FAITHFUL_DEVIATION_M)
    gen["local_controller"] = ctrl
    return gen, q, q_naive


def _figures(kin, q, P, model) -> dict:
    fk = np.array([kin.fk(qi).translation() for qi in q])
    steps = np.abs(np.diff(q, axis=0)).max(axis=1)
    return {"max_joint_jump_rad": float(steps.max()), "max_path_deviation_m": float(np.max(np.linalg.norm(fk - P, axis=1))),
            "collisions": int(model.in_collision_batch(q).sum()), "samples": int(len(q))}


def run(out_dir) -> dict:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scenario = load_builtin_scenario("chapter3_wall")
    hap_map = build_hap_map(scenario)
    model = CollisionModel(scenario)
    demos = {"naive": naive_demonstration()}
    guided, path = guided_demonstration(hap_map, model)
    demos["guided"] = guided
    report = {"schema": schema("lfdia-experiment-ch3-validation"), "experiment": NAME,
              "map": {"poses": len(hap_map), "r_star_size": hap_map.r_star_size, **hap_map.counts(),
                      "build_time_s": hap_map.build_time_s},
              "guided_voxel_path": [int(i) for i in path]}
    joints = {}
    for name, (t, P, Q) in demos.items():
        write_demonstration(out / f"{name}_demonstration.csv", Demonstration.from_arrays(t, P, Q))
        report[name], q, q_naive = _evaluate(hap_map, model, t, P, Q)
        joints[name] = (t, q, q_naive)
    report["plots"] = _plots(out, hap_map, demos, joints)
    write_json(out / "report.json", report)
    return report


def _plots(out, hap_map, demos, joints) -> list:
    plt = pyplot()
    down = np.flatnonzero(np.all(np.isclose(np.abs(hap_map.quaternions), DOWN), axis=1))
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    for ax, (name, (t, P, Q)) in zip(axes, demos.items()):
        layer = down[np.isclose(hap_map.positions[down, 2], 0.25)]
        for k, colour in ((0, "#3cb44b"), (1, "#4363d8"), (2, "#e6194b"), (3, "#f58231")):
            m = layer[hap_map.status[layer] == k]
            ax.scatter(hap_map.positions[m, 0], hap_map.positions[m, 1], s=260, marker="s", c=colour, alpha=0.35,
                       label=hap_map.STATUS_NAMES[k])
        ax.add_patch(plt.Rectangle((-0.3, -0.38), 0.6, 0.06, color="0.4"))
        ax.plot(P[:, 0], P[:, 1], "k-", lw=1.5, label=f"{name} demonstration")
        ax.set_title(f"{name}: voxels at z = 0.25 m, tool down")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_aspect("equal")
        ax.legend(fontsize=7, loc="lower left")
    paths = [save_figure(fig, out / "ch3_demonstrations.png")]
    fig, axes = plt.subplots(2, 2, figsize=(12, 7), sharex="col")
    for c, (name, (t, q, q_naive)) in enumerate(joints.items()):
        axes[0, c].plot(t, q)
        axes[0, c].set_title(f"{name}: R* motion generator")
        axes[1, c].plot(t, q_naive)
        axes[1, c].set_title(f"{name}: local Cartesian controller")
        axes[1, c].set_xlabel("t (s)")
        for r in range(2):
            axes[r, c].set_ylabel("q (rad)")
    paths.append(save_figure(fig, out / "ch3_joints.png"))
    return [p.name for p in paths]
