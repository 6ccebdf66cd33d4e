"""Learn a :class:`~lfdia_drake.mtm.task.LearnedTask` from one demonstration (Section 6.3).

Steps: put the demonstration on a uniform clock
(:func:`lfdia_drake.demonstration.processing.resample_uniform`), segment it
(:mod:`lfdia_drake.mtm.segmentation`), fit one CDMP per skill to the device's
samples in the skill's interval with that skill's parameters
(:mod:`lfdia_drake.mtm.skills`), and record rest poses, gripper phases, object
poses and the MTM-1 time of each skill (:mod:`lfdia_drake.mtm.times`).
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from lfdia_drake.common import rotations as rot
from lfdia_drake.cdmp.basis import MAX_BASIS
from lfdia_drake.cdmp.model import CartesianDmp
from lfdia_drake.demonstration.processing import rest_pose, resample_uniform
from lfdia_drake.demonstration.container import Demonstration
from lfdia_drake.common.errors import DemonstrationError, InputError, LfdiaWarning
from lfdia_drake.mtm.times import skill_mtm
from lfdia_drake.mtm.segmentation import MIN_SAMPLES, SegmentationSettings, segment
from lfdia_drake.demonstration.motion_signals import body_motion, smoothed
from lfdia_drake.mtm.skills import ACCURACY_MODES, parameter_set, roles
from lfdia_drake.mtm.task import ASSEMBLY, GOAL_FRAMES, WORKPIECE, GripperAction, LearnedTask, Skill, compose, inverse

REST_WINDOW_S = 0.1  # a skill's start and goal poses are averaged over this much of its ends, s


def _path_and_turn(demo, a, b, window_s):
    """Path length (m) of the smoothed device positions and total turn (deg) over [a, b] s."""
    keep = (demo.t >= a) & (demo.t <= b)
    p, _ = smoothed(demo.t, demo.device.positions, window_s)
    p = p[keep]
    step = max(1, int(round(0.05 * demo.sample_rate)))  # chords every 0.05 s
    path = float(np.linalg.norm(np.diff(p[::step], axis=0), axis=1).sum())
    q = demo.device.quaternions[keep]
    return path, float(np.degrees(rot.angle_between(q[0], q[-1])))


def _gripper_actions(seg, interval, dmp):
    out = []
    for action, t in (("close", seg.grasp_time), ("open", seg.release_time)):
        if t is not None and interval.t_start <= t <= interval.t_end:
            phase = float(np.exp(-dmp.alpha_s * (t - interval.t_start) / dmp.tau))
            out.append(GripperAction(action, phase, float(t)))
    return out


def _objects(demo, seg):
    objs = {}
    names = [i.name for i in seg.intervals]
    if WORKPIECE in demo.bodies:
        t_grasp_end = seg.intervals[1].t_end if "grasp" in names else demo.t[-1]
        objs[WORKPIECE] = rest_pose(demo, WORKPIECE, demo.t[0], min(t_grasp_end, seg.events.get("t_lift", np.inf)))
        if "release" in names:
            objs["workpiece_final"] = rest_pose(demo, WORKPIECE, seg.intervals[names.index("release")].t_start,
                                                demo.t[-1])
    if ASSEMBLY in demo.bodies:
        objs[ASSEMBLY] = rest_pose(demo, ASSEMBLY, demo.t[0], demo.t[-1])
    return objs


#: Forcing-term fit used for skills unless asked otherwise (see learn_task).
SKILL_WEIGHTS_METHOD = "lstsq"


def learn_task(demo: Demonstration, *, segmentation: str = "auto", accuracy: str = "moderate",
               parameters="table-b5", settings: SegmentationSettings = SegmentationSettings(),
               weights_method: str = SKILL_WEIGHTS_METHOD, differentiation: str = "savgol",
               phase_floor: bool = True) -> LearnedTask:
    """Segment ``demo`` and fit one CDMP per skill.

    Parameters
    ----------
    demo : Demonstration
        Body ``device``; ``workpiece`` and ``assembly_point`` for ``"auto"``.
    segmentation : {"auto", "pauses", "none"}
    accuracy : {"low", "moderate", "high"}
        Accuracy mode: RBFs per second for grasp, position and release.
    parameters : str or ParameterSet
        ``"table-b5"`` (default) or ``"table-4.4"``.
    weights_method : {"lstsq", "lwr"}
        Forcing-term fit of every skill. Default global least squares: at the
        5 to 9 RBFs of a low-accuracy reach or move, the thesis' LWR lets the
        first basis function carry mid-motion forcing into the skill's start,
        a 4 to 8 cm excursion the wrong way (78 mm worst on the shipped
        demonstrations, 9 mm with least squares). ``"lwr"`` reproduces the
        thesis (the ch4-mtm experiment uses it).
    phase_floor : bool
        Give every skill whose count is ``sigma * T`` (Table B.5) at least
        :func:`~lfdia_drake.mtm.skills.phase_basis_floor` RBFs (22): fewer
        cannot follow the skill's start, and the shipped final reach after
        release then moved back towards the part it had released (issue 13).
        False keeps the table's ``sigma * T``; fixed counts (Table 4.4) are
        never changed.

    Raises
    ------
    DemonstrationError
        Too few samples, non-finite values (from the constructors), nothing moving.
    SegmentationError
        ``"auto"`` without the workpiece or assembly point.
    InputError
        Unknown accuracy, parameter set or method.
    """
    params = parameter_set(parameters)
    if accuracy not in ACCURACY_MODES:
        raise InputError(f"accuracy must be one of {ACCURACY_MODES}; got {accuracy!r}")
    if demo.n_samples < MIN_SAMPLES:
        raise DemonstrationError(f"{demo.n_samples} samples, at least {MIN_SAMPLES} needed", path=demo.source)
    demo = resample_uniform(demo)
    seg = segment(demo, segmentation, settings)
    names = [i.name for i in seg.intervals]
    skill_roles = roles(names)
    t0, t1 = seg.crop.t_start, seg.crop.t_end
    start = rest_pose(demo, "device", max(demo.t[0], t0 - 2 * REST_WINDOW_S), t0)
    objects = _objects(demo, seg)
    skills, fit_time = [], 0.0
    window = settings.stillness.window_s
    motion = body_motion(demo.t, demo.device.positions, demo.device.quaternions, settings.stillness)
    for interval, role in zip(seg.intervals, skill_roles):
        part = demo.slice_time(interval.t_start, interval.t_end)
        if part.n_samples < 4:
            raise DemonstrationError(f"skill '{interval.name}' has {part.n_samples} samples, at least 4 needed",
                                     path=demo.source)
        p = params[role]
        n = p.basis_count(interval.duration, accuracy, phase_floor=phase_floor)
        if n > MAX_BASIS:
            warnings.warn(f"skill '{interval.name}' ({interval.duration:.1f} s): {n} basis functions from "
                          f"sigma * T capped at {MAX_BASIS}", LfdiaWarning, stacklevel=2)
            n = MAX_BASIS
        tic = time.perf_counter()
        dmp = CartesianDmp.fit(part.t, part.device.positions, part.device.quaternions, n_basis=n,
                               stiffness=p.stiffness, alpha_s=p.alpha_s, weights_method=weights_method,
                               differentiation=differentiation)
        fit_time += time.perf_counter() - tic
        X_WGoal = rest_pose(demo, "device", interval.t_end - REST_WINDOW_S, interval.t_end)
        X_WStart = rest_pose(demo, "device", interval.t_start, interval.t_start + REST_WINDOW_S)
        frame = GOAL_FRAMES[role]
        X_FGoal = X_WGoal if frame not in objects else compose(inverse(objects[frame]), X_WGoal)
        if frame not in objects:
            frame = "world"
        path, turn = _path_and_turn(demo, interval.t_start, interval.t_end, window)
        inside = (motion.t >= interval.t_start) & (motion.t <= interval.t_end)
        skills.append(Skill(
            name=interval.name, role=role, t_start_s=interval.t_start, t_end_s=interval.t_end, dmp=dmp,
            goal_frame=frame, X_FGoal=X_FGoal, X_WStart=X_WStart, X_WGoal=X_WGoal,
            gripper=_gripper_actions(seg, interval, dmp),
            demonstrated={"duration_s": interval.duration, "peak_speed_m_s": float(motion.speed[inside].max()),
                          "path_m": path, "turn_deg": turn},
            mtm=skill_mtm(role, path, turn), sigma_per_s=None if p.sigma_per_s is None else p.sigma_per_s[accuracy]))
    end = skills[-1].X_WGoal
    gripper_initial = 0.0 if demo.gripper is None else float(demo.gripper[np.searchsorted(demo.t, t0)] >= 0.5)
    return LearnedTask(
        skills=skills, objects=objects, start=start, end=end, accuracy=accuracy, parameters=params.name,
        segmentation={"method": seg.method, "fallback_reason": seg.fallback_reason,
                      "gripper_source": seg.gripper_source, "crop_s": [t0, t1], "settings": settings.to_dict()},
        source=str(demo.source or ""), gripper_initial=gripper_initial, fit_seconds=fit_time)
