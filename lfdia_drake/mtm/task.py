"""The learned task: a sequence of skill CDMPs with gripper phases and object poses.

A :class:`LearnedTask` (built by :func:`lfdia_drake.mtm.learning.learn_task`)
holds, for each skill, its CDMP, its interval on the demonstration's clock,
the gripper actions inside it as phase values ``s`` of the skill's
canonical system (so they stay right under temporal scaling: an action at
``s_a`` happens at ``t = -ln(s_a) tau_rep / alpha_s`` into the skill), and
its goal as a pose relative to the object the goal belongs to
(``X_FGoal``, F = ``goal_frame``).

Relocation (thesis Section 4.3.3, Fig. 4.6): a goal keeps its pose relative
to its object, ``X_WGoal_new = X_WF_new X_FGoal`` (rotations included).
Goal frames:

* ``reach``, ``grasp``: the workpiece (its pose at the start);
* ``move``, ``position``, ``release``: the assembly point. The thesis also
  lists the move under the workpiece; with the grasp kept relative to the
  workpiece, the carried workpiece then arrives at the assembly point as
  demonstrated, so the workpiece's relocation reaches the move through its
  start (the grasp's end), not its goal;
* the final ``reach`` and a ``generic`` skill: the world, unless a new end
  pose is given, which replaces the last skill's goal;
* a new start pose replaces the first skill's start.

Each skill starts where the previous one ended (steady-state hand-over,
Section 4.3.2). Poses are ``(p (3,) m, q (4,) (w, x, y, z))`` tuples.
Saved as JSON with schema ``task`` version 1 (:func:`save_task`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lfdia_drake.common import rotations as rot
from lfdia_drake.cdmp.model import CartesianDmp
from lfdia_drake.cdmp.json_io import cdmp_from_dict, cdmp_to_dict
from lfdia_drake.common.errors import InputError, SchemaError
from lfdia_drake.common.atomic_io import check_schema, schema, write_json
from lfdia_drake.common.json_schema import load_json_text, validate
from lfdia_drake.common.values import show

SCHEMA_NAME = "task"
WORKPIECE, ASSEMBLY, WORLD = "workpiece", "assembly_point", "world"
GOAL_FRAMES = {"reach": WORKPIECE, "grasp": WORKPIECE, "move": ASSEMBLY, "position": ASSEMBLY,
               "release": ASSEMBLY, "reach_final": WORLD, "generic": WORLD}


# -- poses ------------------------------------------------------------------
def pose(p, q) -> tuple:
    """A checked pose ``(p (3,), q (4,))``; InputError on bad shapes or values."""
    p, q = np.asarray(p, float), np.asarray(q, float)
    if p.shape != (3,) or q.shape != (4,) or not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
        raise InputError(f"a pose is a position (3,) in m and a quaternion (4,) (w, x, y, z); got {p!r}, {q!r}")
    return p.copy(), rot.normalize(q)


compose = rot.compose_poses  # X_AC = compose(X_AB, X_BC), poses as (p, q)
inverse = rot.invert_pose


def yaw_of(q) -> float:
    """Heading (rad) of the body's x axis projected on the world xy plane."""
    R = rot.to_rotation_matrix(q)
    return float(np.arctan2(R[1, 0], R[0, 0]))


def pose_from_xyz_yaw(xyz, yaw_deg: float, like_q) -> tuple:
    """Pose at ``xyz`` (m) with absolute yaw ``yaw_deg`` about world z, keeping the
    tilt of ``like_q``: ``q = Rz(yaw - yaw_of(like_q)) like_q``."""
    turn = np.radians(float(yaw_deg)) - yaw_of(like_q)
    return pose(xyz, rot.multiply(rot.from_axis_angle([0.0, 0.0, 1.0], turn), like_q))


def _pose_dict(X) -> dict:
    return {"p_m": X[0], "q_wxyz": X[1]}


def _pose_from(d, where) -> tuple:
    try:
        return pose(d["p_m"], d["q_wxyz"])
    except (KeyError, TypeError) as exc:
        raise SchemaError(f"{where}: pose needs 'p_m' and 'q_wxyz' ({exc})") from None


# -- the task -------------------------------------------------------------------
@dataclass
class GripperAction:
    """``action`` ``"close"`` or ``"open"`` at phase ``phase`` of its skill; ``t_s``
    the demonstration instant (file clock, s)."""

    action: str
    phase: float
    t_s: float

    def time_into_skill(self, tau_s: float, alpha_s: float) -> float:
        """When the action happens (s after the skill's start) under ``tau_s``."""
        return float(-np.log(self.phase) * tau_s / alpha_s)


@dataclass
class Skill:
    """One learned skill.

    Attributes
    ----------
    name, role : str
        MTM-1 skill name and parameter role (:mod:`lfdia_drake.mtm.skills`).
    t_start_s, t_end_s : float
        Interval on the demonstration file's clock, s.
    dmp : CartesianDmp
    goal_frame : str
        Object the goal is attached to (``workpiece``, ``assembly_point``, ``world``).
    X_FGoal : pose
        Goal relative to ``goal_frame`` at demonstration.
    X_WStart, X_WGoal : pose
        Demonstrated start and goal (rest poses) in the world.
    gripper : list of GripperAction
    demonstrated : dict
        ``duration_s``, ``peak_speed_m_s``, ``path_m``, ``turn_deg``.
    mtm : dict
        MTM-1 elements and time (:func:`lfdia_drake.mtm.times.skill_mtm`).
    sigma_per_s : float or None
        RBFs per second used (accuracy mode), None if N was fixed.
    """

    name: str
    role: str
    t_start_s: float
    t_end_s: float
    dmp: CartesianDmp
    goal_frame: str
    X_FGoal: tuple
    X_WStart: tuple
    X_WGoal: tuple
    gripper: list = field(default_factory=list)
    demonstrated: dict = field(default_factory=dict)
    mtm: dict = field(default_factory=dict)
    sigma_per_s: float | None = None

    @property
    def tau_demonstration_s(self) -> float:
        return self.dmp.tau


@dataclass(frozen=True)
class Relocation:
    """New poses at reproduction, each ``(p, q)`` or None (as demonstrated)."""

    workpiece: tuple | None = None
    assembly_point: tuple | None = None
    start: tuple | None = None
    end: tuple | None = None


@dataclass
class LearnedTask:
    """Skills, parameters, gripper phases and object poses of one demonstration.

    Attributes
    ----------
    skills : list of Skill
    objects : dict of str to pose
        Poses at demonstration: ``workpiece`` (at the start),
        ``workpiece_final``, ``assembly_point`` (when tracked).
    start, end : pose
        Device rest poses before the first and after the last skill.
    accuracy : str
    parameters : str
        Parameter set name (:data:`lfdia_drake.mtm.skills.PARAMETER_SETS`).
    segmentation : dict
        ``method``, ``fallback_reason``, ``gripper_source``, ``crop_s``,
        ``settings``.
    source : str
    gripper_initial : float
        Gripper state before the first skill (0 open, 1 closed).
    fit_seconds : float
        Wall time of fitting the CDMPs, s.
    """

    skills: list
    objects: dict
    start: tuple
    end: tuple
    accuracy: str
    parameters: str
    segmentation: dict
    source: str = ""
    gripper_initial: float = 0.0
    fit_seconds: float = 0.0

    @property
    def names(self) -> tuple:
        return tuple(s.name for s in self.skills)

    def frame_pose(self, frame: str, relocation: Relocation) -> tuple | None:
        """World pose of ``frame`` at reproduction (None for the world)."""
        if frame == WORLD:
            return None
        new = getattr(relocation, frame)
        if new is not None:
            return pose(*new)
        if frame not in self.objects:
            raise InputError(f"skill goal frame '{frame}' was not tracked in the demonstration")
        return self.objects[frame]

    def goals(self, relocation: Relocation = Relocation()) -> list:
        """World goal pose of every skill after ``relocation``."""
        for name in (WORKPIECE, ASSEMBLY):
            if getattr(relocation, name) is None:
                continue
            if name not in self.objects:
                raise InputError(f"relocation of '{name}': the task has no such object "
                                 f"(objects: {', '.join(self.objects) or 'none'})")
            if not any(s.goal_frame == name for s in self.skills):
                raise InputError(f"relocation of '{name}' moves no skill goal (skills: {', '.join(self.names)})")
        out = []
        for skill in self.skills:
            X_WF = self.frame_pose(skill.goal_frame, relocation)
            out.append(skill.X_WGoal if X_WF is None else compose(X_WF, skill.X_FGoal))
        if relocation.end is not None:
            out[-1] = pose(*relocation.end)
        return out

    def start_pose(self, relocation: Relocation = Relocation()) -> tuple:
        """Start of the first skill after ``relocation``."""
        return self.start if relocation.start is None else pose(*relocation.start)


# -- JSON ----------------------------------------------------------------------------
def _skill_to_dict(s: Skill) -> dict:
    return {
        "name": s.name, "role": s.role, "t_start_s": s.t_start_s, "t_end_s": s.t_end_s,
        "tau_demonstration_s": s.dmp.tau, "n_basis": s.dmp.n_basis, "stiffness": float(s.dmp.stiffness[0]),
        "alpha_s": s.dmp.alpha_s, "sigma_per_s": s.sigma_per_s, "goal_frame": s.goal_frame,
        "X_FGoal": _pose_dict(s.X_FGoal), "X_WStart": _pose_dict(s.X_WStart), "X_WGoal": _pose_dict(s.X_WGoal),
        "gripper": [{"action": g.action, "phase": g.phase, "t_s": g.t_s} for g in s.gripper],
        "demonstrated": s.demonstrated, "mtm": s.mtm, "cdmp": cdmp_to_dict(s.dmp),
    }


def task_to_dict(task: LearnedTask) -> dict:
    """JSON-ready dict of ``task`` with its ``schema`` field."""
    return {
        "schema": schema(SCHEMA_NAME, 1), "source": task.source, "accuracy": task.accuracy,
        "parameters": task.parameters, "segmentation": task.segmentation,
        "gripper_initial": task.gripper_initial, "fit_seconds": task.fit_seconds,
        "objects": {k: _pose_dict(v) for k, v in task.objects.items()},
        "start": _pose_dict(task.start), "end": _pose_dict(task.end),
        "skills": [_skill_to_dict(s) for s in task.skills],
    }


def _skill_from(d: dict, where: str) -> Skill:
    gripper = []
    for g in d.get("gripper", []):
        if g.get("action") not in ("close", "open") or not 0.0 < float(g.get("phase", -1)) <= 1.0:
            raise SchemaError(f"{where}: gripper action needs action 'close'/'open' and phase in (0, 1]; got {g!r}")
        gripper.append(GripperAction(g["action"], float(g["phase"]), float(g.get("t_s", np.nan))))
    if d.get("goal_frame") not in (WORKPIECE, ASSEMBLY, WORLD):
        raise SchemaError(f"{where}: goal_frame must be one of {(WORKPIECE, ASSEMBLY, WORLD)}; "
                          f"got {d.get('goal_frame')!r}")
    return Skill(
        name=str(d["name"]), role=str(d["role"]), t_start_s=float(d["t_start_s"]), t_end_s=float(d["t_end_s"]),
        dmp=cdmp_from_dict(d["cdmp"], where=f"{where}.cdmp"), goal_frame=d["goal_frame"],
        X_FGoal=_pose_from(d["X_FGoal"], where), X_WStart=_pose_from(d["X_WStart"], where),
        X_WGoal=_pose_from(d["X_WGoal"], where), gripper=gripper, demonstrated=dict(d.get("demonstrated", {})),
        mtm=dict(d.get("mtm", {})), sigma_per_s=d.get("sigma_per_s"))


def task_from_dict(data: dict, *, where: str = "task") -> LearnedTask:
    """Inverse of :func:`task_to_dict`; SchemaError naming ``where``, the skill and
    the path of the first missing or bad value (:mod:`lfdia_drake.mtm.task_schema`)."""
    from lfdia_drake.mtm.task_schema import TASK, check_skill_consistency

    check_schema(data, schema=SCHEMA_NAME, versions=(1,), where=where)
    validate(data, TASK, where=where)
    for k, d in enumerate(data["skills"]):
        check_skill_consistency(d, f"{where}: skills[{k}] ('{d['name']}')")
    try:
        skills = [_skill_from(d, f"{where}: skills[{k}] ('{d['name']}')") for k, d in enumerate(data["skills"])]
        if not skills:
            raise SchemaError(f"{where}: 'skills' is empty")
        task = LearnedTask(
            skills=skills, objects={k: _pose_from(v, f"{where}: objects.{k}") for k, v in data["objects"].items()},
            start=_pose_from(data["start"], f"{where}: start"), end=_pose_from(data["end"], f"{where}: end"),
            accuracy=str(data["accuracy"]), parameters=str(data["parameters"]),
            segmentation=dict(data.get("segmentation", {})), source=str(data.get("source", "")),
            gripper_initial=float(data.get("gripper_initial", 0.0)), fit_seconds=float(data.get("fit_seconds", 0.0)))
        _check_goals(task, where)
        return task
    except KeyError as exc:
        raise SchemaError(f"{where}: missing field {exc.args[0]!r}") from None
    except (TypeError, ValueError, InputError) as exc:
        if isinstance(exc, SchemaError):
            raise
        raise SchemaError(f"{where}: {exc}") from None


#: How far a skill's X_WGoal may be from its frame's pose composed with X_FGoal (m, rad): rounding, not edits.
GOAL_TOLERANCE_M, GOAL_TOLERANCE_RAD = 1e-6, 1e-6


def _check_goals(task: LearnedTask, where: str) -> None:
    """SchemaError unless each skill's X_WGoal is its frame's demonstrated pose composed with X_FGoal
    (X_FGoal itself for the world frame): reproduction reads one or the other, so an edit of one alone
    would be silently ignored or silently used depending on the relocation."""
    for k, s in enumerate(task.skills):
        X_WF = None if s.goal_frame == WORLD else task.objects.get(s.goal_frame)
        if s.goal_frame != WORLD and X_WF is None:
            continue  # frame_pose names the untracked frame where it is needed
        p, q = s.X_FGoal if X_WF is None else compose(X_WF, s.X_FGoal)
        dp = float(np.linalg.norm(p - s.X_WGoal[0]))
        da = float(rot.angle_between(q, s.X_WGoal[1]))
        if dp > GOAL_TOLERANCE_M or da > GOAL_TOLERANCE_RAD:
            frame = "X_FGoal (goal frame world)" if X_WF is None else f"objects.{s.goal_frame} composed with X_FGoal"
            raise SchemaError(f"{where}: skills[{k}] ('{s.name}').X_WGoal = {show(np.round(s.X_WGoal[0], 6))} m "
                              f"disagrees with {frame} by {dp * 1e3:.3g} mm, {np.degrees(da):.3g} deg; "
                              f"edit both or neither")


def save_task(path, task: LearnedTask):
    """Write ``task`` to ``path`` as JSON (atomically)."""
    return write_json(path, task_to_dict(task))


def load_task(path) -> LearnedTask:
    """Read a task written by :func:`save_task`, validated as a whole."""
    return task_from_dict(load_json_text(path), where=str(path))
