"""The README's main job: one demonstration, a changed scene, a simulated UR5e.

1. Learn the MTM-1 task (reach, grasp, move, position, release, reach; one
   CDMP each) from the shipped ``pick_and_place.csv`` (automatic
   segmentation, Table B.5 parameters).
2. Change the scene (scenario ``pick_place_example``): the workpiece moves
   5 cm in -x and +5 cm in y and turns 20 deg about z, the jig moves 4 cm in
   +y and turns -15 deg, and a 12 cm block stands under the move.
3. Reproduce in collaborative mode (speed caps of Section 6.4) with the
   block's superquadric potential field coupled into the move, position
   and final reach (the skills Section 6.4 couples), and check the result
   independently: the exact superquadric clearance of the carried dice to
   the block, the grasp and release poses against the moved objects, and
   Drake's collision model of the whole arm along the joint path
   (closed-form IK with branch continuity).
4. Cross-check the Drake systems: the reach skill's CDMP run as
   ``CanonicalSystem`` + ``CartesianDmpSystem`` in Drake's Simulator
   against the NumPy rollout.
5. Play the reproduction on the simulated UR5e station (motion generator
   with closed-form IK, PD joint control, gripper) and save a Meshcat replay
   (``replay.html``, self-contained) when ``record=True``.

Everything is written to the output folder; ``report.json`` (schema
``task-rollout-report`` plus an ``example`` section) has the figures.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lfdia_drake.common import rotations as rot
from lfdia_drake.data import example_path
from lfdia_drake.demonstration.csv_format import read_demonstration
from lfdia_drake.fields.potential_fields import PotentialField
from lfdia_drake.fields.path_clearance import path_clearance
from lfdia_drake.fields.radial_distance import EndEffectorShape
from lfdia_drake.robot.scenario import load_builtin_scenario
from lfdia_drake.fields.scene import build_field
from lfdia_drake.mtm.task import Relocation, save_task
from lfdia_drake.mtm.learning import learn_task
from lfdia_drake.mtm.output import write_task_outputs
from lfdia_drake.mtm.reproduction import reproduce

SCENARIO = "pick_place_example"
#: Skill roles that carry the block's field (thesis Section 6.4).
AVOIDING_ROLES = ("move", "position", "reach_final")
#: Repulsive gains of the block (5.19): vertical only, so the field lifts the
#: carried dice over the block instead of braking it along the way, which
#: would leave the skill short of its goal when its tau runs out.
BLOCK_GAINS = {"block": {"lam": [0.0, 0.0, 20.0, 0.0, 0.0, 0.0], "iota": 1.0, "eta": 1.0}}
WORKPIECE_SHIFT_M, WORKPIECE_YAW_DEG = np.array([-0.05, 0.05, 0.0]), 20.0
ASSEMBLY_SHIFT_M, ASSEMBLY_YAW_DEG = np.array([0.0, 0.04, 0.0]), -15.0
def relocation_of(task) -> Relocation:
    """The example's new object poses (shift in the world frame, extra yaw about world z)."""
    def moved(pose, shift, yaw_deg):
        return pose[0] + shift, rot.multiply(rot.from_axis_angle([0, 0, 1], np.radians(yaw_deg)), pose[1])

    return Relocation(workpiece=moved(task.objects["workpiece"], WORKPIECE_SHIFT_M, WORKPIECE_YAW_DEG),
                      assembly_point=moved(task.objects["assembly_point"], ASSEMBLY_SHIFT_M, ASSEMBLY_YAW_DEG))


def block_field(scenario, kinematics):
    """Potential field of the block on the carried-dice shape, in the TCP frame
    the CDMPs reproduce (the scenario gives the shape in the flange frame)."""
    field = build_field(scenario, BLOCK_GAINS, end_effector="ee_carrying")
    ee = field.end_effector
    X_TF = kinematics.tool_transform("tcp").inverse()
    q_TE = rot.multiply(rot.from_rotation_matrix(X_TF.rotation().matrix()), rot.from_rotation_matrix(ee.R_TE))
    ee_tcp = EndEffectorShape.make(ee.shape.radii, ee.shape.eps, X_TF.multiply(ee.p_TE), q_TE, name=ee.shape.name)
    return PotentialField(ee_tcp, field.shapes)


def run_example(out_dir, *, record: bool = True, demo_name: str = "pick_and_place.csv") -> dict:
    from lfdia_drake.robot.collision import CollisionModel

    out = Path(out_dir)
    demo = read_demonstration(example_path(demo_name))
    task = learn_task(demo, segmentation="auto")
    save_task(out / "task.json", task)
    scenario = load_builtin_scenario(SCENARIO)
    model = CollisionModel(scenario)
    field = block_field(scenario, model.kinematics)
    avoiding = [i for i, s in enumerate(task.skills) if s.role in AVOIDING_ROLES]
    relocation = relocation_of(task)
    plain = reproduce(task, mode="collaborative", relocation=relocation)
    run = reproduce(task, mode="collaborative", relocation=relocation,
                    couplings={i: field.coupling() for i in avoiding})
    report = write_task_outputs(out, task, run, relocation=relocation, demo=demo)
    report["example"] = {
        "demonstration": demo_name, "scenario": SCENARIO,
        "relocation": {"workpiece_shift_m": WORKPIECE_SHIFT_M, "workpiece_yaw_deg": WORKPIECE_YAW_DEG,
                       "assembly_point_shift_m": ASSEMBLY_SHIFT_M, "assembly_point_yaw_deg": ASSEMBLY_YAW_DEG},
        "block_gains": BLOCK_GAINS,
        "avoiding_skills": [task.skills[i].name for i in avoiding],
        "block_clearance": _block_clearance(field, plain, run, avoiding),
        "object_offsets": _object_check(task, demo, run, relocation),
        "arm_path": _arm_path_check(model, run),
        "drake_check": _drake_check(task),
    }
    if record:
        report["example"]["station"] = _station_run(run, scenario, out / "replay.html")
        report["files"].append("replay.html")
    from lfdia_drake.common.atomic_io import write_json

    write_json(out / "report.json", report)
    return report


def _block_clearance(field, plain, run, skills) -> dict:
    """Exact (certified) clearance of the carried-dice shape to the block over
    ``skills``, without and with the field."""
    ee, block = field.end_effector, field.shapes[0].shape
    out = {}
    for name, r in (("without_field", plain), ("with_field", run)):
        k = np.isin(r.skill_index, skills)
        c = path_clearance(ee, block, "obstacle", r.positions[k], r.quaternions[k])
        out[name] = {"min_exact_clearance_m": c["min_m"], "penetration_free": bool(c["min_m"] > 0.0)}
    return out


def _object_check(task, demo, run, relocation) -> dict:
    """The tool's pose at the gripper's close and open instants, in the frame
    of the workpiece and of the assembly point: reproduced (moved objects)
    against demonstrated (the recorded device pose at the demonstration's
    own instant). Relocation keeps these offsets (Section 4.3.3)."""
    out = {}
    for name, obj, action in (("grasp", "workpiece", "close"), ("release", "assembly_point", "open")):
        t_dem = next(g.t_s for s in task.skills for g in s.gripper if g.action == action)
        i = int(np.argmin(np.abs(demo.t - t_dem)))
        k = _gripper_switch(run.gripper, closing=(action == "close"))
        p_dem, q_dem = _pose_in(*task.objects[obj], demo.device.positions[i], demo.device.quaternions[i])
        p_new, q_new = _pose_in(*getattr(relocation, obj), run.positions[k], run.quaternions[k])
        out[name] = {"t_s": float(run.t[k]), "offset_change_m": float(np.linalg.norm(p_new - p_dem)),
                     "offset_change_deg": float(np.degrees(rot.angle_between(q_new, q_dem)))}
    return out


def _gripper_switch(g, *, closing: bool) -> int:
    steps = np.diff(np.asarray(g, float))
    k = np.flatnonzero(steps > 0.5) if closing else np.flatnonzero(steps < -0.5)
    return int(k[0] + 1)


def _pose_in(p_WO, q_WO, p_WT, q_WT):
    """(p_OT, q_OT): tool pose in object frame O."""
    q_OW = rot.conjugate(q_WO)
    return rot.to_rotation_matrix(q_OW) @ (np.asarray(p_WT) - p_WO), rot.multiply(q_OW, q_WT)


def _arm_path_check(model, run, stride: int = 5) -> dict:
    """Joint path of the whole reproduction and the arm's clearance to the
    scene (bench, post) in Drake's collision model, every ``stride`` samples."""
    from lfdia_drake.diagrams.reproduction import start_configuration
    from lfdia_drake.robot.motion import poses_to_joint_trajectory

    kin = model.kinematics
    idx = np.arange(0, len(run.t), stride)
    poses = [rot.to_rigid_transform(run.positions[i], run.quaternions[i]) for i in idx]
    q0 = start_configuration(kin, run.positions[0], run.quaternions[0], frame="tcp",
                             q_near=model.scenario.initial_position)
    jt = poses_to_joint_trajectory(kin, run.t[idx], poses, q_start=q0, frame="tcp")
    clearance = np.array([model.clearance(q) for q in jt.q])
    return {"samples": int(len(idx)), "max_joint_step_rad": jt.max_step_rad, "joint_speed_ratio": jt.speed_ratio,
            "executable": jt.executable, "warnings": jt.warnings,
            "min_arm_clearance_m": float(np.min(clearance)), "collision_free": bool(np.min(clearance) > 0.0)}


def _drake_check(task) -> dict:
    from lfdia_drake.diagrams.cdmp_diagram import simulate_cdmp

    dmp = task.skills[0].dmp
    numpy_run = dmp.rollout(dt=0.05)
    drake_run = simulate_cdmp(dmp, dt=0.05, accuracy=1e-7)
    return {"skill": task.skills[0].name, "integrator": "Drake default (RK3, error-controlled), accuracy 1e-7",
            "max_position_difference_m": float(np.abs(drake_run.positions - numpy_run.positions).max()),
            "max_orientation_difference_rad": float(rot.angle_between(drake_run.quaternions,
                                                                      numpy_run.quaternions).max())}


def _station_run(run, scenario, html_path) -> dict:
    from lfdia_drake.diagrams.meshcat_tools import start_meshcat
    from lfdia_drake.diagrams.reproduction import simulate_trajectory_on_station

    meshcat = start_meshcat()
    station = simulate_trajectory_on_station(run.t, run.positions, run.quaternions, scenario, gripper=run.gripper,
                                             meshcat=meshcat, html_path=html_path)
    dp, dq = station.tracking_error()
    return {"ik_ok": station.ik_ok, "max_tool_position_error_m": dp, "max_tool_orientation_error_rad": dq,
            "simulated_s": float(station.t[-1]), "replay": Path(html_path).name}
