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
#: station's plant step used for it (s): one plant step per control step (SAP
#: integrates the arm's PD drives implicitly, so 10 ms is stable; the example's
#: verification figures move by < 0.2 mm against 5 ms); see docs/benchmarks.md.
CONTROL_PERIOD_S, PLANT_TIME_STEP_S = 0.01, 0.01


@dataclass
class Reproduction:
    """What :func:`run_reproduction` produced: the ``report`` (as written),
    the ``rollout`` (TaskRollout of the closed loop), the ``run``
    (ClosedLoopRun), the ``plan``, the NumPy ``reference`` and, when the
    map's voxel obstacles were added, ``plain_reference``: the NumPy
    reproduction without them, whose path chose the voxels."""

    report: dict
    rollout: TaskRollout
    run: object
    plan: object
    reference: TaskRollout
    # what the live arm run needs to be the verified Diagram: the MotionGenerator's R* reference (--map), the
    # link repulsion (--link-repulsion) and a factory of a fresh tracker (--track; a system lives in one Diagram)
    live: dict | None = None
    plain_reference: TaskRollout | None = None


@contextmanager
def simulation_progress(desc: str = "closed loop"):
    """A callback ``(t_s, expected_s)`` driving a progress bar of simulated
    seconds, ``12.3/33.7 sim s`` (a bar on a terminal, a line every 30 s in a
    log, see :mod:`lfdia_drake.common.progress`). ``expected_s`` is the
    run's expected length; a run that goes on longer stretches the total."""
    from lfdia_drake.common.progress import bar

    state = {"bar": None}

    def update(t, expected):
        if state["bar"] is None:
            state["bar"] = bar(total=round(expected, 1), desc=desc, unit="sim s", decimals=1)
        b = state["bar"]
        if t > b.total:
            b.total = round(t, 1)
        # the count set, not accumulated: a sum of rounded steps drifts (0.48000000000000015)
        b.n = round(t, 2)
        b.refresh()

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


def scenes_from_scenario(task, scenario, kinematics, gains, relocation=None) -> tuple:
    """``(field, scenes, skill_scenes)`` from a scenario's skill lists.

    A skill is coupled when an end-effector shape names its role in its
    ``skills`` list and a shape with ``gains`` is in its scene; skills with
    the same end-effector and shapes share a scene. ``gains`` None: no
    coupling, ``(None, (), {})``. With ``relocation``, goal shapes move with
    the assembly point (:func:`relocated_goal_shapes`).
    """
    if gains is None:
        return None, (), {}
    gains = {k: v for k, v in gains.items() if k != "voxels"}  # the map's obstacles, not a scenario shape
    scenario = relocated_goal_shapes(task, scenario, relocation)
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


def relocated_goal_shapes(task, scenario, relocation):
    """``scenario`` with its goal superquadrics moved with the assembly point (Table B.5: the goal is
    the workpiece's place at the task's end, so it follows the jig); unchanged without a relocated
    assembly point or when the task has none."""
    import dataclasses

    from lfdia_drake.mtm.task import compose, inverse

    new = getattr(relocation, "assembly_point", None) if relocation is not None else None
    if new is None or "assembly_point" not in task.objects:
        return scenario
    X_new_old = compose(new, inverse(task.objects["assembly_point"]))
    entries = []
    for e in scenario.superquadrics:
        if e.role == "goal":
            p, q = compose(X_new_old, (np.asarray(e.position, float), np.asarray(e.quaternion, float)))
            e = dataclasses.replace(e, position=[float(v) for v in p], quaternion=[float(v) for v in q])
        entries.append(e)
    return dataclasses.replace(scenario, superquadrics=entries)


@dataclass
class VoxelCoupling:
    """The complement of R* as imaginary obstacles (thesis Section 6.4): ``field`` (the voxel
    superquadrics, :mod:`lfdia_drake.hap.voxel_obstacles`), ``scenes`` (one CouplingScene per
    scene of the main coupling, same index; ``enabled=()`` where the voxels do not act),
    ``skills`` (indices of the skills they act in), ``end_effector`` (its name), ``gains``."""

    field: object
    scenes: list
    skills: list
    end_effector: str
    gains: dict

    @property
    def names(self) -> list:
        return [s.name for s in self.field.shapes]

    def report(self) -> dict:
        return {"count": len(self.field.shapes), "end_effector": self.end_effector, "gains": self.gains,
                "skills": self.skills,
                "boxes": [{"name": s.name, "center_m": s.shape.p_WS.tolist(), "radii_m": s.shape.radii.tolist()}
                          for s in self.field.shapes]}


def load_gains(path, *, flag: str = "--gains"):
    """A field gains YAML (docs/formats.md): superquadric name -> field gains (None without a path)."""
    import yaml

    from lfdia_drake.common.errors import InputError

    if path is None:
        return None
    from lfdia_drake.common.inputs import read_input_text
    from lfdia_drake.fields.scene import field_gains_of

    try:
        data = yaml.safe_load(read_input_text(path, what=flag))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise InputError(f"{flag} {path}: {' '.join(str(exc).split())}") from None
    if not isinstance(data, dict):
        raise InputError(f"{flag} {path}: expected a mapping of shape name to gains")
    if "schema" in data:  # optional in hand-written files; the shipped ones carry it
        from lfdia_drake.common.atomic_io import check_schema

        check_schema(data, schema="lfdia.field_gains", where=f"{flag} {path}")
        data = {k: v for k, v in data.items() if k != "schema"}
    for name, g in data.items():  # a wrong field here, not as a TypeError in the field's constructor
        try:
            field_gains_of(name, g)
        except InputError as exc:
            raise InputError(f"{flag} {path}: {exc}") from None
    return data


def split_voxel_gains(gains):
    """``(gains without 'voxels', the voxels' gains)``: a gains file may name ``voxels`` (the HAP map's
    imaginary obstacles, not a scenario shape); Table B.5's gains when it does not."""
    from lfdia_drake.hap.voxel_obstacles import VOXEL_GAINS

    if gains is None or "voxels" not in gains:
        return gains, dict(VOXEL_GAINS)
    rest = {k: v for k, v in gains.items() if k != "voxels"}
    return rest, dict(gains["voxels"])


def map_frame_poses(rollout, kinematics, frame: str):
    """Poses (positions (n, 3) m, quaternions (n, 4)) of tool frame ``frame`` along a TCP rollout."""
    X_TM = kinematics.tool_transform("tcp").inverse().multiply(kinematics.tool_transform(frame))
    p_TM, R_TM = X_TM.translation(), X_TM.rotation().matrix()
    R = np.asarray(rot.to_rotation_matrix(rollout.quaternions))
    positions = np.asarray(rollout.positions, float) + np.einsum("nij,j->ni", R, p_TM)
    q_TM = rot.from_rotation_matrix(R_TM)
    return positions, rot.multiply(np.asarray(rollout.quaternions, float), q_TM)


def voxel_coupling(task, scenario, kinematics, hap_map, path, scenes, skill_scenes, *, gains,
                   end_effector: str = "ee_voxels", near_m: float = 0.15) -> tuple:
    """``(VoxelCoupling or None, scenes, skill_scenes)``: the complement-of-R* cells near ``path``
    (a TaskRollout of TCP poses, e.g. the plain reproduction) as obstacles.

    The end-effector that feels them is the scenario's ``end_effector`` shape
    (Table B.5's shape "for voxels"; its ``skills`` list decides where they
    act, empty: every skill) or, when the scenario has none, Table B.5's
    4 cm cube at the map's task-space frame in every skill. A skill with
    voxels but no scene of its own gets an empty main scene. None when no
    cell near the path is outside R*.
    """
    import dataclasses

    from lfdia_drake.fields.potential_fields import FieldShape, PotentialField
    from lfdia_drake.fields.radial_distance import EndEffectorShape
    from lfdia_drake.fields.scene import scene_shapes
    from lfdia_drake.fields.superquadric import Superquadric
    from lfdia_drake.hap.voxel_obstacles import VOXEL_END_EFFECTOR_RADII, VOXEL_EPS, voxel_obstacles
    from lfdia_drake.systems.superquadric_coupling import CouplingScene

    frame = hap_map.task_space.frame
    p, q = map_frame_poses(path, kinematics, frame)
    shapes = voxel_obstacles(hap_map, p, q, near_m=near_m)
    if not shapes:
        return None, scenes, skill_scenes
    ees, _ = scene_shapes(scenario)
    entry = next((e for e in scenario.superquadrics if e.role == "end_effector" and e.name == end_effector), None)
    if entry is not None:
        ee, roles = tcp_end_effector(ees[end_effector], kinematics), set(entry.skills)
    else:
        p_FM = kinematics.tool_transform(frame).translation()
        ee = tcp_end_effector(EndEffectorShape(Superquadric.make(VOXEL_END_EFFECTOR_RADII, VOXEL_EPS, p_FM,
                                                                 name="voxel_end_effector")), kinematics)
        end_effector, roles = "voxel_end_effector (Table B.5, at the map frame)", set()
    g = dict(gains)
    field = PotentialField(ee, [FieldShape(s, "obstacle", lam=np.asarray(g.get("lam", [0.0] * 6), float),
                                           iota=float(g.get("iota", 1.0)), eta=float(g.get("eta", 1.0)))
                                for s in shapes])
    skills = [k for k, s in enumerate(task.skills) if not roles or s.role in roles]
    scenes, skill_scenes = list(scenes), dict(skill_scenes)
    for k in skills:  # a skill the voxels act in needs a scene index from the sequencer
        if k not in skill_scenes:
            scenes.append(CouplingScene(None, ()))
            skill_scenes[k] = len(scenes) - 1
    names = tuple(s.name for s in shapes)
    used = {skill_scenes[k] for k in skills}
    vscenes = [CouplingScene(ee, names if j in used else ()) for j in range(len(scenes))]
    # a scene shared by a voxel skill and one without voxels must split
    for k, j in list(skill_scenes.items()):
        if j in used and k not in skills:
            scenes.append(dataclasses.replace(scenes[j]))
            vscenes.append(CouplingScene(ee, ()))
            skill_scenes[k] = len(scenes) - 1
    return VoxelCoupling(field, vscenes, skills, end_effector, g), scenes, skill_scenes


def r_star_reference(hap_map, kinematics):
    """``reference(X_WT, q) -> q_ref`` for the MotionGenerator (TCP poses): the R* configuration
    nearest to the pose's IK branches (:class:`lfdia_drake.hap.motion.RStarReference`, Section 3.5),
    the pose taken to the map's task-space frame first."""
    from lfdia_drake.hap.motion import RStarReference

    ref = RStarReference(hap_map, kinematics)
    X_TM = kinematics.tool_transform("tcp").inverse().multiply(kinematics.tool_transform(ref.frame))

    def reference(X_WT, q_prev=None):
        return ref(X_WT.multiply(X_TM), q_prev)

    reference.r_star = ref
    return reference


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


def check_relocated_workpiece(task, relocation, scenario) -> None:
    """InputError when the simulated dice would start inside one of the scenario's objects."""
    from lfdia_drake.diagrams.station import check_workpiece_clear

    X_WW = (relocation or Relocation()).workpiece or task.objects.get("workpiece")
    if X_WW is not None:
        moved = relocation is not None and relocation.workpiece is not None
        check_workpiece_clear(X_WW, scenario, what="--workpiece: the workpiece" if moved else
                              "the task's demonstrated workpiece")


def run_reproduction(task, scenario, out_dir, *, mode: str = "industrial", taus=None,
                     relocation: Relocation = Relocation(), field=None, scenes=(), skill_scenes=None,
                     hap_map=None, record: bool = False, demo=None, progress=None, workpiece=None,
                     plant_time_step: float = PLANT_TIME_STEP_S, map_obstacles: bool = True,
                     voxel_gains=None, voxel_end_effector: str = "ee_voxels",
                     voxel_near_m: float = 0.15, link_repulsion=None,
                     track: dict | None = None) -> Reproduction:
    """Run steps 1 to 3 of the module docstring; write the outputs.

    ``field``, ``scenes``, ``skill_scenes``: the coupling (see
    :func:`~lfdia_drake.diagrams.closed_loop_plan.plan_task`).
    ``workpiece``: simulate the dice (default: when the task knows the
    workpiece and the assembly point). ``hap_map``: a HAP map for the R*
    share (None: ``in_region_fraction`` is null); with it the
    MotionGenerator takes R*'s configurations as its reference
    (:func:`r_star_reference`) and, with ``map_obstacles``, the complement
    of R* within ``voxel_near_m`` of the NumPy reproduction's path becomes
    obstacles of the skills' scenes (:func:`voxel_coupling`, thesis 6.4;
    ``voxel_gains`` default Table B.5's; report section ``voxels``). ``link_repulsion``: a
    :class:`~lfdia_drake.robot.link_repulsion.LinkRepulsion` coupled in the
    closed loop (issue 23; report ``link_repulsion``). ``track``: tracked objects
    live (:func:`make_tracker`'s keywords); the report's
    ``closed_loop.tracking`` says what the tracker gave and what it refused.
    """
    from lfdia_drake.diagrams.closed_loop import simulate_closed_loop
    from lfdia_drake.diagrams.closed_loop_plan import numpy_couplings, plan_task
    from lfdia_drake.diagrams.verification import verify_run
    from lfdia_drake.mtm.output import write_task_outputs
    from lfdia_drake.common import progress as phases
    from lfdia_drake.robot.collision import CollisionModel

    if workpiece is not False:
        check_relocated_workpiece(task, relocation, scenario)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    skill_scenes = dict(skill_scenes or {})
    phases.phase(f"reproducing the {len(task.skills)} skills in NumPy (the closed loop's reference)")
    model = CollisionModel(scenario)
    t0 = time.perf_counter()
    couplings = numpy_couplings(field, list(scenes), skill_scenes) if skill_scenes else None
    ref = reproduce(task, mode=mode, taus=taus, relocation=relocation, dt=CONTROL_PERIOD_S, couplings=couplings)
    voxels, reference, plain = None, None, None
    if hap_map is not None:
        reference = r_star_reference(hap_map, model.kinematics)
        if map_obstacles:
            from lfdia_drake.hap.voxel_obstacles import VOXEL_GAINS

            voxels, scenes, skill_scenes = voxel_coupling(
                task, scenario, model.kinematics, hap_map, ref, list(scenes), skill_scenes,
                gains=VOXEL_GAINS if voxel_gains is None else voxel_gains, end_effector=voxel_end_effector,
                near_m=voxel_near_m)
        if voxels is not None:
            if field is None:  # voxels without --gains: an empty main field on the voxels' end-effector
                from lfdia_drake.fields.potential_fields import PotentialField

                field = PotentialField(voxels.field.end_effector, [])
            phases.phase(f"reproducing again with {len(voxels.names)} voxel obstacle(s) of the map's "
                         "complement of R*")
            plain = ref
            ref = reproduce(task, mode=mode, taus=taus, relocation=relocation, dt=CONTROL_PERIOD_S,
                            couplings=numpy_couplings(field, list(scenes), skill_scenes, voxels))
    numpy_wall = time.perf_counter() - t0
    if workpiece is None:
        workpiece = all(n in task.objects for n in ("workpiece", "assembly_point")) and \
            any(g.action == "close" for s in task.skills for g in s.gripper)
    phases.phase("planning the skills on the UR5e and building the closed-loop Diagram")
    plan = plan_task(task, taus=[s.tau_s for s in ref.skills], relocation=relocation, field=field,
                     scenes=scenes, skill_scenes=skill_scenes, X_FT=model.kinematics.tool_transform("tcp"),
                     workpiece=workpiece, open_width_m=scenario.initial_gripper_opening, voxels=voxels)
    meshcat = None
    if record:
        from lfdia_drake.diagrams.meshcat_tools import frame_bench, start_meshcat

        meshcat = start_meshcat(announce=False)  # it only records replay.html; its URL dies with the job
        frame_bench(meshcat)
    tracker = None if track is None else make_tracker(plan, task, relocation, **track)
    run = simulate_closed_loop(plan, scenario, kinematics=model.kinematics, period=CONTROL_PERIOD_S,
                               plant_time_step=plant_time_step, meshcat=meshcat,
                               html_path=out / "replay.html" if record else None, progress=progress,
                               reference=reference, link_repulsion=link_repulsion, tracker=tracker)
    phases.phase("verifying the run from the plant and writing the outputs")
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
                    "enabled": list(sc.enabled) if sc.enabled is not None else None,
                    "voxels": list(plan.voxel_scenes[i].enabled) if voxels is not None else []}
                   for i, sc in enumerate(plan.scenes)] if skill_scenes else [],
        "motion_generator_reference": "r_star" if reference is not None else "measured",
        "tracking": None if tracker is None else tracker.summary(),
        "numpy_reference": {"wall_s": numpy_wall, "real_time_factor": ref.duration / max(numpy_wall, 1e-9),
                            "max_position_difference_m": _difference(ref, run)},
    }
    report["voxels"] = None if hap_map is None else (
        voxels.report() if voxels is not None else {"count": 0, "map_obstacles": bool(map_obstacles)})
    if link_repulsion is not None:
        report["link_repulsion"] = link_repulsion_report(link_repulsion, run, ref)
        report["files"].append(plot_link_repulsion(link_repulsion, run, ref, out).name)
    if record:
        report["files"].append("replay.html")
    write_json(out / "report.json", report)
    live = {"reference": reference, "link_repulsion": link_repulsion,
            "tracker": None if track is None else (lambda: make_tracker(plan, task, relocation, **track))}
    return Reproduction(report=report, rollout=rollout, run=run, plan=plan, reference=ref, live=live,
                        plain_reference=plain)


def link_repulsion_report(link_field, run, ref) -> dict:
    """The ``link_repulsion`` object of a report: links, obstacles, distance
    measure, each pair's smallest field distance (m) along the run, and the
    commanded TCP path length (m) against the NumPy reference's (which has no
    arm, hence no link repulsion): the extra path the links cost."""
    def length(p):
        return float(np.linalg.norm(np.diff(np.asarray(p)[:, :3], axis=0), axis=1).sum())

    d = run.link_distances
    nl, no = link_field.shape
    mins = d.min(axis=0).reshape(nl, no) if d is not None and len(d) else np.full((nl, no), np.nan)
    path, ref_path = length(run.pose), length(ref.positions)
    return {"links": link_field.link_names, "obstacles": link_field.obstacle_names,
            "distance": link_field.distance,
            "min_distance_m": {ln: {on: float(mins[a, b]) for b, on in enumerate(link_field.obstacle_names)}
                               for a, ln in enumerate(link_field.link_names)},
            "path_length_m": path, "reference_path_length_m": ref_path, "extra_path_length_m": path - ref_path}


def plot_link_repulsion(link_field, run, ref, out_dir) -> Path:
    """``link_repulsion.png``: each link-obstacle field distance over time (m), and the commanded TCP
    path against the NumPy reference's (no arm, so no link repulsion) in x-z and x-y."""
    from lfdia_drake.common.plotting import pyplot, save_figure

    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    nl, no = link_field.shape
    if run.link_distances is not None:
        for a, ln in enumerate(link_field.link_names):
            for b, on in enumerate(link_field.obstacle_names):
                axes[0].plot(run.t, run.link_distances[:, a * no + b], label=f"{ln} - {on}")
    axes[0].axhline(0.0, color="k", lw=0.8)
    axes[0].set(xlabel="t (s)", ylabel=f"{link_field.distance} distance (m)", title="link field distances")
    axes[0].legend(fontsize=8)
    for ax, (i, j) in zip(axes[1:], ((0, 2), (0, 1))):
        ax.plot(ref.positions[:, i], ref.positions[:, j], color="0.6", label="reference (no links)")
        ax.plot(run.pose[:, i], run.pose[:, j], label="closed loop with link repulsion")
        ax.set(xlabel="xyz"[i] + " (m)", ylabel="xyz"[j] + " (m)", title="TCP path", aspect="equal")
        ax.legend(fontsize=8)
    return save_figure(fig, Path(out_dir) / "link_repulsion.png")


def make_tracker(plan, task, relocation, *, channel: str, url: str | None = None, stale_s: float = 0.2,
                 max_speed_m_s: float = 1.0, lcm=None):
    """An :class:`~lfdia_drake.systems.tracked_poses.LcmTrackedPoses` for ``plan``: the task's workpiece and
    assembly point at the relocation's (or demonstrated) poses, the field's superquadrics at the scenario's."""
    from lfdia_drake.common.lcm_links import open_lcm
    from lfdia_drake.systems.tracked_poses import LcmTrackedPoses

    objects = {}
    for name in ("workpiece", "assembly_point"):
        pose = getattr(relocation, name, None) or task.objects.get(name)
        if pose is not None:
            objects[name] = pose
    shapes = [] if plan.field is None else [(s.name, s.shape.p_WS, s.shape.q_WS) for s in plan.field.shapes]
    if lcm is None:
        lcm = open_lcm(url)
    return LcmTrackedPoses(lcm, channel, objects=objects, shapes=shapes, stale_s=stale_s, max_speed_m_s=max_speed_m_s,
                           period=CONTROL_PERIOD_S)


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
    live = result.live or {}
    tracker = live["tracker"]() if live.get("tracker") is not None else None
    try:
        station_run, hw = run_closed_loop_on_rtde(
            result.plan, scenario, result.run, robot_ip=robot_ip,
            verification={"passed": bool(v["accepted"]), "reasons": v.get("refused_because")}, confirmed=confirmed,
            kinematics=model.kinematics, collision=model, rtde_config=rtde_config, tube_m=tube_m,
            margin_m=margin_m, tracked=tracked, tracker=tracker, reference=live.get("reference"),
            link_repulsion=live.get("link_repulsion"))
    except (HardwareError, KeyboardInterrupt) as exc:
        reason = "interrupted" if isinstance(exc, KeyboardInterrupt) else "not started"
        detail = interrupt_detail(exc) + " before streaming" if isinstance(exc, KeyboardInterrupt) else str(exc)
        _write_hardware(out_dir, result.report, {
            "robot_ip": robot_ip, "controller": controller, "stop_reason": reason, "detail": detail, "ticks": 0,
            "verification": {"accepted": False, "refused_because": [f"{reason}: {detail}"]}})
        raise
    from lfdia_drake.diagrams.hardware_verification import command_latency

    dp, dq = station_run.tracking_error(latency_s=command_latency(hw))  # as the arm verification judges it
    hardware = dict(hw.summary(), robot_ip=robot_ip, controller=controller, max_tool_position_error_m=dp,
                    max_tool_orientation_error_rad=dq)
    hardware["verification"] = _verify_on_arm(result, scenario, station_run, hw, robot_ip, acceptance)
    hardware["deviation"] = _deviation(hw)
    _write_hardware(out_dir, result.report, hardware)
    if hw.interrupt is not None:
        raise hw.interrupt
    return hardware, station_run


def _verify_on_arm(result, scenario, station_run, hw, robot_ip, acceptance) -> dict:
    """:func:`verify_arm_run` of the arm run; the workpiece is read from the stand-in when it simulates one."""
    from lfdia_drake.common.errors import HardwareError
    from lfdia_drake.diagrams.hardware_verification import verify_arm_run
    from lfdia_drake.hardware.connection import stand_in_state

    workpiece, state = None, None
    if hw.interrupt is None:
        try:
            state = stand_in_state(robot_ip)
        except HardwareError:
            state = None
        workpiece = None if state is None else state.get("workpiece")
    from lfdia_drake.diagrams.verification import clearance_along
    from lfdia_drake.robot.collision import CollisionModel

    r = result.rollout
    clearance = clearance_along(CollisionModel(scenario), result.plan, station_run.q,
                                tracked=station_run.tracked_poses) if len(station_run.q) else None
    out = verify_arm_run(station_run, hw, planned_t=r.t - r.t[0], planned_gripper=r.gripper,
                         open_width_m=scenario.initial_gripper_opening, acceptance=acceptance, workpiece=workpiece,
                         clearance=clearance, deviated_at_s=(hw.monitor or {}).get("tube_suspended_at_s"))
    return _with_controller_timing(out, state)


def _with_controller_timing(verification: dict, state: dict | None) -> dict:
    """The stand-in's own account of its time keeping during the run (``controller_timing``), and, when it ran
    late, ``controller_late`` saying so -- first among the reasons of a refused run: a stop on its stale clock or
    missed sends are then the stand-in's, not the client's. A real controller has no such account (None)."""
    from lfdia_drake.apps.ur_sim import stand_in_late

    timing = None if state is None else (state.get("timing") or {}).get("program")
    verification["controller_timing"] = timing
    late = None if timing is None else stand_in_late(timing)
    verification["controller_late"] = late
    if late is not None and not verification["accepted"]:
        verification["refused_because"].insert(0, late)
    return verification


def _deviation(hw) -> dict | None:
    """``hardware.deviation``: whether and why the live run deviated from the verified plan (the monitor's)."""
    from lfdia_drake.diagrams.hardware_monitor import deviation_report

    return deviation_report(hw.monitor, hw.stop_reason) if hw.monitor else None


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
