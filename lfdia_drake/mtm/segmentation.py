"""Segmentation of a demonstration into MTM-1 skills (thesis Section 4.3.2, 6.3).

Two segmenters return a :class:`Segmentation` with contiguous skill
intervals on the demonstration's clock, from the first to the last motion:

``"auto"`` (:func:`segment_auto`, rules in :mod:`lfdia_drake.mtm.rules`)
    From the distances of Table 4.3 (L2 norms of positions, m): device to
    workpiece ``d_dw``, workpiece to its initial position ``d_w0``, workpiece
    to assembly point ``d_wa`` (and device to assembly point ``d_da``). The
    workpiece's motion span (latest initial state ``t_lift``, earliest final
    state ``t_seat``) is where ``d_w0`` leaves and the distance to the final
    position reaches their plateaus. The transition rules of Section 4.3.2,
    each resolved to the middle of the device's pause at the transition
    (a human stops between elements; neighbours meet mid-pause), or to its
    slowest instant if it does not stop:

    * reach -> grasp: the last pause after the *latest* entry of the device
      into the workpiece's proximity sphere (``workpiece_proximity_m``) and
      before the grasp dwell, so approaches without a grasp do not make
      false transitions;
    * grasp -> move: the middle of the grasp dwell, the device pause that
      ends as the workpiece leaves its initial state (start of the carry:
      ``d_dw`` plateau while ``d_w0`` grows);
    * move -> position: the last pause after the latest entry of the
      workpiece into the assembly point's proximity sphere
      (``assembly_proximity_m``) and before the final ``d_wa`` plateau;
    * position -> release: the middle of the pause in which the final
      ``d_wa`` plateau starts;
    * release -> reach: the last pause before the device leaves the
      assembly point's proximity sphere; if it never leaves, the task ends
      with the release (five skills).

``"pauses"`` (:func:`segment_pauses`)
    The operator marks each transition by a stop of at least
    ``min_pause_s`` (Section 4.4): 5 stops give reach, grasp, move,
    position, release, reach; 4 stops give the five skills without the final
    reach.

When the expected sequence is not found, both return one ``"generic"``
skill over the whole motion (parameterised as moving, Section 6.3) with a
:class:`~lfdia_drake.common.errors.LfdiaWarning` stating why.

Gripper instants: from the ``gripper`` signal's edges when recorded;
otherwise from the distances. The gripper acts while the device rests with
the workpiece, in the dwells ``[pause start, t_lift]`` and
``[t_seat, pause end]``; without a signal the close is placed in the middle
of the grasp skill's part of the grasp dwell and the open in the middle of
the release skill's part of the release dwell.
"""

from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass, field

import numpy as np

from lfdia_drake.demonstration.container import Demonstration
from lfdia_drake.demonstration.processing import crop_stationary, motion_span
from lfdia_drake.common.errors import DemonstrationError, LfdiaWarning, SegmentationError
from lfdia_drake.common.skill_names import GENERIC
from lfdia_drake.demonstration.motion_signals import StillnessSettings, body_motion
from lfdia_drake.mtm.pauses import segment_by_pauses
from lfdia_drake.mtm.rules import ASSEMBLY, WORKPIECE, Fallback, auto_boundaries, estimate_gripper, gripper_edges
from lfdia_drake.mtm.rules import distances as _distances

SEQUENCE = ("reach", "grasp", "move", "position", "release", "reach")
METHODS = ("auto", "pauses")
MIN_SAMPLES = 10  # fewest samples of a demonstration to segment or learn; each skill needs at least 4


@dataclass(frozen=True)
class SegmentationSettings:
    """Thresholds of the segmenters (SI units).

    Attributes
    ----------
    workpiece_proximity_m : float
        Radius of the workpiece's proximity sphere, m (device to workpiece).
    assembly_proximity_m : float
        Radius of the assembly point's proximity sphere, m (workpiece or
        device to assembly point).
    moved_m : float
        Displacement from its initial (final) position beyond which the
        workpiece has left its initial (not reached its final) state, m.
    min_pause_s : float
        Shortest stop that marks a transition for ``"pauses"``, s, as
        detected: a detected stop includes the slow ends of the motions
        around it and lasts about 0.2 to 0.5 s longer than the true stop
        (measured on the synthetic demonstrations: deliberate stops of
        0.5 s and more are detected as 0.7 s and more, slow stretches of a
        motion as at most 0.52 s).
    min_dwell_pause_s : float
        Shortest stop counted as a pause by ``"auto"``, s.
    min_skill_s : float
        Shortest skill accepted, s.
    carry_tolerance_m : float
        Largest spread (max - min) of the smoothed device-workpiece
        distance while the workpiece moves; larger means the device does
        not carry it, m.
    dwell_probe_s : float
        The device is taken to rest with the workpiece this long before the
        workpiece leaves its initial state and after it reaches its final
        state (the gripper dwells), s.
    stillness : StillnessSettings
        Speed thresholds of pauses and of the crop.
    max_release_travel_m : float
        ``"pauses"`` with four stops reads the demonstration as reach ..
        release without a final reach; if the device then travels farther
        than this from where the release starts, a stop was probably missed
        and a warning says so, m. (Generated demonstrations: releases move
        at most 0.062 m, a release merged with the retreat at least 0.31 m.)
    """

    workpiece_proximity_m: float = 0.12
    assembly_proximity_m: float = 0.12
    moved_m: float = 0.01
    min_pause_s: float = 0.6
    min_dwell_pause_s: float = 0.02
    min_skill_s: float = 0.2
    carry_tolerance_m: float = 0.03
    dwell_probe_s: float = 0.1
    stillness: StillnessSettings = field(default_factory=StillnessSettings)
    max_release_travel_m: float = 0.15

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class SkillInterval:
    """One skill: ``name`` and ``t_start``, ``t_end`` in s on the demonstration's clock."""

    name: str
    t_start: float
    t_end: float

    @property
    def duration(self) -> float:
        return self.t_end - self.t_start


@dataclass
class Segmentation:
    """Result of a segmenter.

    Attributes
    ----------
    method : str
        ``"auto"``, ``"pauses"`` or ``"none"`` (one generic skill asked for).
    intervals : list of SkillInterval
        Contiguous, covering ``[crop.t_start, crop.t_end]``; the transitions
        are sample times of the demonstration.
    grasp_time, release_time : float or None
        Gripper close and open instants, s.
    gripper_source : str or None
        ``"signal"``, ``"distances"``, ``"pauses"`` or None.
    fallback_reason : str or None
        Why the expected sequence was not found (then one generic skill).
    crop : Crop
        Motion span used.
    events : dict
        Instants found on the way (s), e.g. ``t_lift``, ``t_seat``, pauses.
    """

    method: str
    intervals: list
    grasp_time: float | None
    release_time: float | None
    gripper_source: str | None
    fallback_reason: str | None
    crop: object
    events: dict = field(default_factory=dict)

    @property
    def names(self) -> tuple:
        return tuple(i.name for i in self.intervals)

    @property
    def boundaries(self) -> list:
        """Transition instants (s) between consecutive skills."""
        return [i.t_end for i in self.intervals[:-1]]


def distances(demo: Demonstration, settings: SegmentationSettings = SegmentationSettings()) -> dict:
    """Smoothed distances (n,) m of Table 4.3 (see :func:`lfdia_drake.mtm.rules.distances`)."""
    return _distances(demo, settings.stillness.window_s)


def _intervals(bounds, crop, names, min_skill_s, t):
    """Contiguous intervals between the crop ends, cut at ``bounds`` snapped to samples of ``t``."""
    snapped = [float(t[int(np.argmin(np.abs(t - b)))]) for b in bounds]
    cuts = [crop.t_start, *snapped, crop.t_end]
    if np.any(np.diff(cuts) < min_skill_s):
        k = int(np.argmin(np.diff(cuts)))
        raise Fallback(f"skill '{names[k]}' would last {cuts[k + 1] - cuts[k]:.3f} s, less than "
                        f"min_skill_s = {min_skill_s:g} s")
    return [SkillInterval(n, float(a), float(b)) for n, a, b in zip(names, cuts[:-1], cuts[1:])]


def _generic(demo, crop, method, reason, events=None):
    warnings.warn(f"{demo.source or 'demonstration'}: expected sequence of skills not found ({reason}); "
                  "learning one generic skill parameterised as moving", LfdiaWarning, stacklevel=3)
    return Segmentation(method, [SkillInterval(GENERIC, crop.t_start, crop.t_end)], None, None, None, reason,
                        crop, dict(events or {}))


def segment_auto(demo: Demonstration, settings: SegmentationSettings = SegmentationSettings()) -> Segmentation:
    """Distance-based segmentation (see the module docstring).

    Raises
    ------
    SegmentationError
        If the workpiece or assembly point is not tracked.
    DemonstrationError
        If nothing moves.
    """
    distances(demo, settings)  # checks the bodies before anything else
    crop = motion_span(demo, settings.stillness)
    cropped, _ = crop_stationary(demo, crop)
    d = distances(cropped, settings)
    motion = body_motion(cropped.t, cropped.device.positions, cropped.device.quaternions, settings.stillness)
    events = {}
    try:
        bounds = auto_boundaries(cropped, d, motion, settings, events)
        intervals = _intervals(bounds, crop, SEQUENCE[:len(bounds) + 1], settings.min_skill_s, demo.t)
    except Fallback as exc:
        return _generic(demo, crop, "auto", str(exc), events)
    close, open_ = gripper_edges(demo, crop.t_start, crop.t_end)
    source = "signal"
    if close is None:
        close, open_ = estimate_gripper(events["grasp_pause"], events["seat_pause"], events["t_lift"],
                                         events["t_seat"])
        source = "distances"
    return Segmentation("auto", intervals, close, open_, source, None, crop, events)


def segment_pauses(demo: Demonstration, settings: SegmentationSettings = SegmentationSettings()) -> Segmentation:
    """Segmentation by the operator's stops (see the module docstring)."""
    crop = motion_span(demo, settings.stillness)
    cropped, _ = crop_stationary(demo, crop)
    motion = body_motion(cropped.t, cropped.device.positions, cropped.device.quaternions, settings.stillness)
    res = segment_by_pauses(motion, crop.t_start, crop.t_end, min_pause_s=settings.min_pause_s)
    events = {"pauses": res.all_pauses}
    if res.reason is not None:
        return _generic(demo, crop, "pauses", res.reason, events)
    try:
        intervals = _intervals(res.boundaries, crop, SEQUENCE[:len(res.boundaries) + 1], settings.min_skill_s,
                               demo.t)
    except Fallback as exc:
        return _generic(demo, crop, "pauses", str(exc), events)
    _warn_if_release_travels(demo, intervals, settings)
    close, open_ = gripper_edges(demo, crop.t_start, crop.t_end)
    source = "signal"
    if close is None:
        close, open_ = estimate_gripper(res.pauses[1], res.pauses[3])
        source = "pauses"
    return Segmentation("pauses", intervals, close, open_, source, None, crop, events)


def _warn_if_release_travels(demo, intervals, settings) -> None:
    last = intervals[-1]
    if last.name != "release":
        return
    k = (demo.t >= last.t_start) & (demo.t <= last.t_end)
    p = demo.device.positions[k]
    travel = float(np.linalg.norm(p - p[0], axis=1).max()) if len(p) else 0.0
    if travel > settings.max_release_travel_m:
        warnings.warn(
            f"segmentation 'pauses': the last skill 'release' ({last.t_start:.2f} .. {last.t_end:.2f} s) moves "
            f"the device {travel:.3f} m > max_release_travel_m = {settings.max_release_travel_m:g} m; a stop "
            f"before the final reach was probably missed (shorter than min_pause_s = {settings.min_pause_s:g} s)",
            LfdiaWarning, stacklevel=3)


def segment(demo: Demonstration, method: str = "auto",
            settings: SegmentationSettings = SegmentationSettings()) -> Segmentation:
    """Segment with ``method`` in ``("auto", "pauses", "none")``; ``"none"`` gives one generic skill.

    Raises DemonstrationError for fewer than ``MIN_SAMPLES`` samples.
    """
    if demo.n_samples < MIN_SAMPLES:
        raise DemonstrationError(f"{demo.n_samples} samples, at least {MIN_SAMPLES} needed to segment",
                                 path=demo.source)
    if method == "auto":
        return segment_auto(demo, settings)
    if method == "pauses":
        return segment_pauses(demo, settings)
    if method == "none":
        crop = motion_span(demo, settings.stillness)
        return Segmentation("none", [SkillInterval(GENERIC, crop.t_start, crop.t_end)], None, None, None,
                            None, crop)
    raise SegmentationError(f"segmentation method must be one of {(*METHODS, 'none')}; got {method!r}")


__all__ = ["SEQUENCE", "GENERIC", "METHODS", "WORKPIECE", "ASSEMBLY", "SegmentationSettings", "SkillInterval",
           "Segmentation", "distances", "segment", "segment_auto", "segment_pauses"]
