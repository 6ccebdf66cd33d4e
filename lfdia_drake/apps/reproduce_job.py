"""Reproduce a learned task in the closed-loop Drake Diagram and write the results.

The path of ``lfdia reproduce`` and ``lfdia example`` (thesis Section 6.4):

1. The NumPy reproduction (:func:`lfdia_drake.mtm.reproduction.reproduce`)
   resolves the mode into one tau per skill and is the fast reference.
2. The closed-loop Diagram (:mod:`lfdia_drake.diagrams.closed_loop`) runs
   the task on the simulated station with those taus: sequencer, CDMPs,
   skill-dependent coupling scenes, motion generator on the measured arm,
   the dice carried by the gripper into the jig.
3. :func:`lfdia_drake.diagrams.verification.verify_run` checks what the
   plant measured; ``report.json`` gets a ``verification`` object (and
   ``accepted`` / ``refused_because``) and a ``closed_loop`` section with
   the run's speed and its difference to the NumPy reference.

Outputs in the folder: ``trajectory.csv`` (the commanded TCP path with the
measured gripper state and skill names), ``report.json``, ``task_time.png``
and, with ``record``, ``replay.html`` (Meshcat, dice and jig shown).
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from lfdia_drake.common import rotations as rot
from lfdia_drake.common.atomic_io import write_json
from lfdia_drake.mtm.reproduction import SkillRun, TaskRollout, reproduce
from lfdia_drake.mtm.skills import parameter_set
from lfdia_drake.mtm.task import Relocation

#: Control period of the closed loop (s; the NumPy reproduction's dt) and the
#: station's plant step used for it (s); see docs/benchmarks.md for why.
CONTROL_PERIOD_S, PLANT_TIME_STEP_S = 0.01, 0.005


@dataclass
class Reproduction:
    """What :func:`run_reproduction` produced: the ``report`` (as written),
    the ``rollout`` (TaskRollout of the closed loop), the ``run``
    (ClosedLoopRun), the ``plan`` and the NumPy ``reference``."""

    report: dict
    rollout: TaskRollout
    run: object
    plan: object
    reference: TaskRollout


@contextmanager
def simulation_progress(desc: str = "closed loop"):
    """A callback ``(t_s, max_time_s)`` driving a progress bar of simulated
    seconds (shown on a terminal only, see :mod:`lfdia_drake.common.progress`)."""
    from lfdia_drake.common.progress import bar

    state = {"bar": None, "t": 0.0}

    def update(t, t_max):
        if state["bar"] is None:
            state["bar"] = bar(total=round(t_max, 1), desc=desc, unit="sim s")
        state["bar"].update(round(t - state["t"], 2))
        state["t"] = t

    try:
        yield update
    finally:
        if state["bar"] is not None:
            state["bar"].close()


def closed_loop_rollout(task, run, plan, mode: str) -> TaskRollout:
    """The closed-loop run as a :class:`TaskRollout` (commanded TCP poses) for the task outputs."""
    t, p = run.t, run.pose[:, :3]
    q = rot.make_continuous(run.pose[:, 3:] / np.linalg.norm(run.pose[:, 3:], axis=1, keepdims=True))
    v = np.gradient(p, t, axis=0)
    dq = rot.multiply(q[1:], rot.conjugate(q[:-1]))
    w = rot.quaternion_to_rotation_vector(dq) / np.diff(t)[:, None]
    w = np.vstack([w, w[-1:]])
    half = 0.5 * (plan.settings.open_width_m + plan.settings.closed_width_m)
    grip = (run.gripper_opening < half).astype(float)
    skill = np.clip(run.skill, 0, len(task.skills) - 1)
    params = parameter_set(task.parameters)
    runs = []
    for k, (sk, log, step) in enumerate(zip(task.skills, run.skills, plan.steps)):
        m = skill == k
        if not m.any() or log["t_start_s"] is None:
            continue
        piece = SimpleNamespace(positions=p[m], quaternions=q[m], velocities=v[m])
        t0 = log["t_start_s"]
        t1 = log["t_end_s"] if log["t_end_s"] is not None else float(t[m][-1])
        grips = [(g.action, t0 + g.time_into_skill(step.tau_s, sk.dmp.alpha_s)) for g in sk.gripper]
        runs.append(SkillRun(sk.name, sk.role, step.tau_s, sk.dmp.tau, t0, t1, (p[m][0], q[m][0]), step.goal, piece,
                             float(np.linalg.norm(v[m], axis=1).max()),
                             params[sk.role].speed_cap_m_s if mode == "collaborative" else None, grips))
    return TaskRollout(t=t, positions=p, quaternions=q, velocities=v, angular_velocities=w, skill_index=skill,
                       gripper=grip, skills=runs, mode=mode)


def tcp_end_effector(ee, kinematics):
    """A flange-frame end-effector shape (as scenarios give them) in the TCP
    frame the CDMPs reproduce (Section 6.4: the TCP-to-centre transform)."""
    from lfdia_drake.fields.radial_distance import EndEffectorShape

    X_TF = kinematics.tool_transform("tcp").inverse()
    q_TE = rot.multiply(rot.from_rotation_matrix(X_TF.rotation().matrix()), rot.from_rotation_matrix(ee.R_TE))
    return EndEffectorShape.make(ee.shape.radii, ee.shape.eps, X_TF.multiply(ee.p_TE), q_TE, name=ee.shape.name)


def scenes_from_scenario(task, scenario, kinematics, gains) -> tuple:
    """``(field, scenes, skill_scenes)`` from a scenario's skill lists.

    A skill is coupled when an end-effector shape names its role in its
    ``skills`` list and a shape with ``gains`` is in its scene; skills with
    the same end-effector and shapes share a scene. ``gains`` None: no
    coupling, ``(None, (), {})``.
    """
    if gains is None:
        return None, (), {}
    from lfdia_drake.common.errors import InputError
    from lfdia_drake.fields.potential_fields import PotentialField
    from lfdia_drake.fields.scene import build_field, scene_shapes
    from lfdia_drake.systems.superquadric_coupling import CouplingScene

    names = {e.name: e for e in scenario.superquadrics if e.role == "end_effector"}
    if not names:
        raise InputError(f"--gains: scenario '{scenario.name}' has no end-effector superquadric")
    base = build_field(scenario, gains, end_effector=next(iter(names)))
    field = PotentialField(tcp_end_effector(base.end_effector, kinematics), base.shapes)
    scenes, keys, skill_scenes = [], {}, {}
    for k, skill in enumerate(task.skills):
        ees, shapes = scene_shapes(scenario, skill=skill.role)
        ee = [n for n in ees if skill.role in names[n].skills]
        on = tuple(n for n in gains if n in shapes)
        if not ee or not on:
            continue
        key = (ee[0], on)
        if key not in keys:
            keys[key] = len(scenes)
            scenes.append(CouplingScene(tcp_end_effector(ees[ee[0]], kinematics), on))
        skill_scenes[k] = keys[key]
    return field, scenes, skill_scenes


def _difference(ref, run) -> list:
    """Largest commanded-position difference (m) per skill, Diagram vs NumPy, at common instants."""
    ref_steps = np.round(ref.t / CONTROL_PERIOD_S).astype(int)
    out = []
    for k in range(len(ref.skills)):
        m = run.skill == k
        idx = np.searchsorted(ref_steps, np.round(run.t[m] / CONTROL_PERIOD_S).astype(int))
        ok = idx < len(ref.t)
        out.append(float(np.abs(run.pose[m][ok, :3] - ref.positions[idx[ok]]).max()) if ok.any() else None)
    return out


def run_reproduction(task, scenario, out_dir, *, mode: str = "industrial", taus=None,
                     relocation: Relocation = Relocation(), field=None, scenes=(), skill_scenes=None,
                     hap_map=None, record: bool = False, demo=None, progress=None, workpiece=None,
                     plant_time_step: float = PLANT_TIME_STEP_S) -> Reproduction:
    """Run steps 1 to 3 of the module docstring; write the outputs.

    ``field``, ``scenes``, ``skill_scenes``: the coupling (see
    :func:`~lfdia_drake.diagrams.closed_loop_plan.plan_task`).
    ``workpiece``: simulate the dice (default: when the task knows the
    workpiece and the assembly point). ``hap_map``: a HAP map for the R*
    share (None: ``in_region_fraction`` is null).
    """
    from lfdia_drake.diagrams.closed_loop import simulate_closed_loop
    from lfdia_drake.diagrams.closed_loop_plan import numpy_couplings, plan_task
    from lfdia_drake.diagrams.verification import verify_run
    from lfdia_drake.mtm.output import write_task_outputs
    from lfdia_drake.robot.collision import CollisionModel

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    skill_scenes = dict(skill_scenes or {})
    model = CollisionModel(scenario)
    t0 = time.perf_counter()
    couplings = numpy_couplings(field, list(scenes), skill_scenes) if skill_scenes else None
    ref = reproduce(task, mode=mode, taus=taus, relocation=relocation, dt=CONTROL_PERIOD_S, couplings=couplings)
    numpy_wall = time.perf_counter() - t0
    if workpiece is None:
        workpiece = all(n in task.objects for n in ("workpiece", "assembly_point")) and \
            any(g.action == "close" for s in task.skills for g in s.gripper)
    plan = plan_task(task, taus=[s.tau_s for s in ref.skills], relocation=relocation, field=field,
                     scenes=scenes, skill_scenes=skill_scenes, X_FT=model.kinematics.tool_transform("tcp"),
                     workpiece=workpiece, open_width_m=scenario.initial_gripper_opening)
    meshcat = None
    if record:
        from lfdia_drake.diagrams.meshcat_tools import frame_bench, start_meshcat

        meshcat = start_meshcat()
        frame_bench(meshcat)
    run = simulate_closed_loop(plan, scenario, kinematics=model.kinematics, period=CONTROL_PERIOD_S,
                               plant_time_step=plant_time_step, meshcat=meshcat,
                               html_path=out / "replay.html" if record else None, progress=progress)
    verification = verify_run(run, plan, task, model, hap_map=hap_map)
    rollout = closed_loop_rollout(task, run, plan, ref.mode)
    report = write_task_outputs(out, task, rollout, relocation=relocation, demo=demo)
    report["verification"] = verification
    report["closed_loop"] = {
        "status": run.status, "stop_reason": run.stop_reason, "simulated_s": float(run.t[-1]),
        "wall_s": run.wall_s, "real_time_factor": run.real_time_factor,
        "control_period_s": CONTROL_PERIOD_S, "plant_time_step_s": plant_time_step,
        "scenes": [{"skills": [plan.steps[k].name for k, j in skill_scenes.items() if j == i],
                    "end_effector": sc.end_effector.shape.name if sc.end_effector is not None else None,
                    "enabled": list(sc.enabled) if sc.enabled is not None else None}
                   for i, sc in enumerate(plan.scenes)] if skill_scenes else [],
        "numpy_reference": {"wall_s": numpy_wall, "real_time_factor": ref.duration / max(numpy_wall, 1e-9),
                            "max_position_difference_m": _difference(ref, run)},
    }
    if record:
        report["files"].append("replay.html")
    write_json(out / "report.json", report)
    return Reproduction(report=report, rollout=rollout, run=run, plan=plan, reference=ref)


def play_on_arm(result: Reproduction, scenario, out_dir, *, robot_ip: str, confirmed: bool,
                rtde_config=None, acceptance=None, controller: dict | None = None, tube_m: float | None = None,
                margin_m: float = 0.0, tracked=None) -> tuple:
    """Run the closed-loop reproduction ``result`` live on the UR arm at ``robot_ip``; judge what the arm did.

    :func:`~lfdia_drake.diagrams.hardware_reproduction.run_closed_loop_on_rtde`
    runs the verified run's Diagram (sequencer, CDMP, coupling, motion
    generator) on the arm, checked against the verified run (the tool
    within ``tube_m`` of its path while no tracked object moved; after a
    move the predicted clearance above ``margin_m``); it moves
    only when ``result``'s verification accepted the run and ``confirmed``.
    Its figures (stop reason, ticks, tick cost and jitter, measured tool
    tracking error in m and rad) and the arm run's own verification
    (:func:`~lfdia_drake.diagrams.hardware_verification.verify_arm_run`
    with ``acceptance``; against the stand-in ``lfdia ur-sim`` also where its
    simulated workpiece ended) go into ``out_dir/report.json`` under
    ``hardware``, added to the report already there (the simulated run's,
    kept whatever happens on the arm). A run that could not start, or was
    interrupted (Ctrl-C, SIGTERM, SIGHUP: the arm is stopped first), is
    written with its reason, then the error is raised again. ``controller``
    (what :func:`~lfdia_drake.hardware.connection.probe_arm` found) goes
    into ``hardware.controller``. Returns ``(hardware dict, StationRun)``.
    """
    from lfdia_drake.common.errors import HardwareError
    from lfdia_drake.diagrams.hardware_loop import interrupt_detail
    from lfdia_drake.diagrams.hardware_reproduction import run_closed_loop_on_rtde
    from lfdia_drake.robot.collision import CollisionModel

    v = result.report["verification"]
    model = CollisionModel(scenario)
    try:
        station_run, hw = run_closed_loop_on_rtde(
            result.plan, scenario, result.run, robot_ip=robot_ip,
            verification={"passed": bool(v["accepted"]), "reasons": v.get("refused_because")}, confirmed=confirmed,
            kinematics=model.kinematics, collision=model, rtde_config=rtde_config, tube_m=tube_m,
            margin_m=margin_m, tracked=tracked)
    except (HardwareError, KeyboardInterrupt) as exc:
        reason = "interrupted" if isinstance(exc, KeyboardInterrupt) else "not started"
        detail = interrupt_detail(exc) + " before streaming" if isinstance(exc, KeyboardInterrupt) else str(exc)
        _write_hardware(out_dir, result.report, {
            "robot_ip": robot_ip, "controller": controller, "stop_reason": reason, "detail": detail, "ticks": 0,
            "verification": {"accepted": False, "refused_because": [f"{reason}: {detail}"]}})
        raise
    dp, dq = station_run.tracking_error()
    hardware = dict(hw.summary(), robot_ip=robot_ip, controller=controller, max_tool_position_error_m=dp,
                    max_tool_orientation_error_rad=dq)
    hardware["verification"] = _verify_on_arm(result, scenario, station_run, hw, robot_ip, acceptance)
    _write_hardware(out_dir, result.report, hardware)
    if hw.interrupt is not None:
        raise hw.interrupt
    return hardware, station_run


def _verify_on_arm(result, scenario, station_run, hw, robot_ip, acceptance) -> dict:
    """:func:`verify_arm_run` of the arm run; the workpiece is read from the stand-in when it simulates one."""
    from lfdia_drake.common.errors import HardwareError
    from lfdia_drake.diagrams.hardware_verification import verify_arm_run
    from lfdia_drake.hardware.connection import stand_in_state

    workpiece = None
    if hw.interrupt is None:
        try:
            state = stand_in_state(robot_ip)
        except HardwareError:
            state = None
        workpiece = None if state is None else state.get("workpiece")
    r = result.rollout
    return verify_arm_run(station_run, hw, planned_t=r.t - r.t[0], planned_gripper=r.gripper,
                          open_width_m=scenario.initial_gripper_opening, acceptance=acceptance, workpiece=workpiece)


def _write_hardware(out_dir, report: dict, hardware: dict) -> None:
    """Add ``hardware`` to ``out_dir/report.json`` (the completed report when it is there, else ``report``)."""
    import json

    path = Path(out_dir) / "report.json"
    try:
        on_disk = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        on_disk = None
    base = on_disk if isinstance(on_disk, dict) and "schema" in on_disk else report
    base["hardware"] = report["hardware"] = hardware
    write_json(path, base)
