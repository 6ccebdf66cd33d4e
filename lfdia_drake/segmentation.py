"""Segmentation of a demonstration into MTM-1 skills (thesis Section 4.3.2, 6.3).

Two segmenters return a :class:`Segmentation` with contiguous skill
intervals on the demonstration's clock, from the first to the last motion:

``"auto"`` (:func:`segment_auto`)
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
:class:`~lfdia_drake.errors.LfdiaWarning` stating why.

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
from scipy.signal import savgol_filter

from .demonstration import DEVICE, Demonstration
from .demo_processing import crop_stationary, motion_span
from .errors import DemonstrationError, LfdiaWarning, SegmentationError
from .segmentation_pauses import (
    StillnessSettings, body_motion, mid, pauses, rest_around, runs, segment_by_pauses, slowest_instant,
)

SEQUENCE = ("reach", "grasp", "move", "position", "release", "reach")
GENERIC = "generic"
METHODS = ("auto", "pauses")
WORKPIECE, ASSEMBLY = "workpiece", "assembly_point"
MIN_SAMPLES = 10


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


# -- signals -----------------------------------------------------------------
def _smooth(demo, values, window_s):
    dt = float(np.median(np.diff(demo.t)))
    w = max(5, int(round(window_s / dt)) | 1)
    w = min(w, len(values) - (1 - len(values) % 2))
    return savgol_filter(values, w, 2, axis=0, mode="interp") if w >= 5 else np.asarray(values, float)


def distances(demo: Demonstration, settings: SegmentationSettings = SegmentationSettings()) -> dict:
    """Smoothed distances (n,) m of Table 4.3: ``device_workpiece``,
    ``workpiece_initial``, ``workpiece_final``, ``workpiece_assembly``,
    ``device_assembly``; initial/final = mean of the first/last 0.2 s."""
    for body in (WORKPIECE, ASSEMBLY):
        if body not in demo.bodies:
            raise SegmentationError(
                f"segmentation 'auto' needs the bodies '{WORKPIECE}' and '{ASSEMBLY}'; body '{body}' is "
                f"missing (bodies: {', '.join(demo.bodies)}); use segmentation 'pauses' or 'none'")
    w = settings.stillness.window_s
    dev = _smooth(demo, demo.device.positions, w)
    wp = _smooth(demo, demo.body(WORKPIECE).positions, w)
    ap = _smooth(demo, demo.body(ASSEMBLY).positions, w)
    edge = max(1, int(round(0.2 * demo.sample_rate)))
    norm = lambda a: np.linalg.norm(a, axis=1)  # noqa: E731
    return {
        "t": demo.t,
        "device_workpiece": norm(dev - wp),
        "workpiece_initial": norm(wp - wp[:edge].mean(axis=0)),
        "workpiece_final": norm(wp - wp[-edge:].mean(axis=0)),
        "workpiece_assembly": norm(wp - ap),
        "device_assembly": norm(dev - ap),
    }


def _last_entry(t, d, radius, before):
    """Latest time (s) before ``before`` at which ``d`` goes from >= radius to < radius
    (``t[0]`` if it never was outside); None if ``d`` is outside at ``before``."""
    idx = np.flatnonzero(t <= before)
    if len(idx) == 0 or d[idx[-1]] >= radius:
        return None
    outside = np.flatnonzero(d[idx] >= radius)
    return float(t[outside[-1] + 1]) if len(outside) else float(t[0])


def _first_exit(t, d, radius, after):
    idx = np.flatnonzero((t >= after) & (d >= radius))
    return None if len(idx) == 0 else float(t[idx[0]])


# -- auto ------------------------------------------------------------------------
class _Fallback(Exception):
    """Internal: the expected sequence was not found (message says why)."""


def _workpiece_span(demo, d, settings):
    """Latest initial state ``t_lift`` and earliest final state ``t_seat`` of the
    workpiece (s): where its smoothed distance from its initial (final) position
    last (first) is within the rest limit, around its first (last) sample more
    than ``moved_m`` away."""
    t = demo.t
    moved = np.flatnonzero(d["workpiece_initial"] > settings.moved_m)
    if len(moved) == 0:
        raise _Fallback(f"the workpiece never moves more than moved_m = {settings.moved_m:g} m "
                        f"(largest displacement {d['workpiece_initial'].max():.4f} m): no grasp")
    unseated = np.flatnonzero(d["workpiece_final"] > settings.moved_m)
    wp = demo.body(WORKPIECE)
    limit = body_motion(t, wp.positions, wp.quaternions, settings.stillness).rest_limit_m
    i_lift, i_seat = moved[0], unseated[-1]
    while i_lift > 0 and d["workpiece_initial"][i_lift] > limit:
        i_lift -= 1
    while i_seat < len(t) - 1 and d["workpiece_final"][i_seat] > limit:
        i_seat += 1
    t_lift, t_seat = float(t[i_lift]), float(t[i_seat])
    if t_seat > t[-1] - settings.min_skill_s:
        raise _Fallback(f"the workpiece is still moving at the end of the demonstration (t = {t[-1]:.2f} s): "
                        "it is never placed")
    carried = d["device_workpiece"][(t >= t_lift) & (t <= t_seat)]
    if carried.max() - carried.min() > settings.carry_tolerance_m:
        raise _Fallback(f"the device-workpiece distance varies by {carried.max() - carried.min():.3f} m while "
                        f"the workpiece moves (carry_tolerance_m = {settings.carry_tolerance_m:g} m): "
                        "the device does not carry it")
    if d["workpiece_assembly"][-1] >= settings.assembly_proximity_m:
        raise _Fallback(f"the workpiece ends {d['workpiece_assembly'][-1]:.3f} m from the assembly point, outside "
                        f"assembly_proximity_m = {settings.assembly_proximity_m:g} m: nothing was placed")
    return t_lift, t_seat


def _pause_containing(ps, t_ref, *, which):
    """The pause ending last at or before ``t_ref`` (``which='ends_by'``) or the
    first one ending after it (``'ends_after'``), with a 0.15 s slack."""
    if which == "ends_by":
        cands = [p for p in ps if p[0] <= t_ref + 0.15]
        return cands[-1] if cands else None
    cands = [p for p in ps if p[1] >= t_ref - 0.15]
    return cands[0] if cands else None


def _boundary_between(motion, ps, t_from, t_to):
    """Middle of the first pause inside ``(t_from, t_to)``, else the slowest instant there."""
    inside = [p for p in ps if p[0] >= t_from and p[1] <= t_to]
    return mid(inside[0]) if inside else slowest_instant(motion, t_from, t_to)


def _auto_boundaries(demo, d, motion, settings, events):
    t = demo.t
    t_lift, t_seat = _workpiece_span(demo, d, settings)
    ps = pauses(motion, min_duration_s=settings.min_dwell_pause_s)
    grasp_pause = (_pause_containing(ps, t_lift, which="ends_by")
                   or rest_around(motion, t_lift - settings.dwell_probe_s))
    seat_pause = (_pause_containing(ps, t_seat, which="ends_after")
                  or rest_around(motion, t_seat + settings.dwell_probe_s))
    if grasp_pause is None or seat_pause is None:
        raise _Fallback("the device does not rest at the workpiece before it moves or at the assembly point "
                        "after it is placed")
    t_near_w = _last_entry(t, d["device_workpiece"], settings.workpiece_proximity_m, grasp_pause[0])
    t_near_a = _last_entry(t, d["workpiece_assembly"], settings.assembly_proximity_m, seat_pause[0])
    if t_near_w is None or t_near_a is None:
        what = "device to the workpiece" if t_near_w is None else "workpiece to the assembly point"
        raise _Fallback(f"the {what} is not within its proximity threshold when it comes to rest")
    b_grasp = _boundary_between(motion, ps, t_near_w, grasp_pause[0])
    b_position = _boundary_between(motion, ps, t_near_a, seat_pause[0])
    bounds = [b_grasp, mid(grasp_pause), b_position, mid(seat_pause)]
    t_exit = _first_exit(t, d["device_assembly"], settings.assembly_proximity_m, seat_pause[1])
    if t_exit is not None:
        bounds.append(_boundary_between(motion, ps, seat_pause[1], t_exit))
    events.update(t_lift=t_lift, t_seat=t_seat, grasp_pause=grasp_pause, seat_pause=seat_pause,
                  device_near_workpiece=t_near_w, workpiece_near_assembly=t_near_a, device_leaves_assembly=t_exit)
    return bounds


def _intervals(bounds, crop, names, min_skill_s, t):
    """Contiguous intervals between the crop ends, cut at ``bounds`` snapped to samples of ``t``."""
    snapped = [float(t[int(np.argmin(np.abs(t - b)))]) for b in bounds]
    cuts = [crop.t_start, *snapped, crop.t_end]
    if np.any(np.diff(cuts) < min_skill_s):
        k = int(np.argmin(np.diff(cuts)))
        raise _Fallback(f"skill '{names[k]}' would last {cuts[k + 1] - cuts[k]:.3f} s, less than "
                        f"min_skill_s = {min_skill_s:g} s")
    return [SkillInterval(n, float(a), float(b)) for n, a, b in zip(names, cuts[:-1], cuts[1:])]


def _gripper_edges(demo, t0, t1):
    """First close (rising through 0.5) and last open edge in ``[t0, t1]``, s."""
    if demo.gripper is None:
        return None, None
    closed = demo.gripper >= 0.5
    spans = [(demo.t[a], demo.t[b]) for a, b in runs(closed)]
    spans = [s for s in spans if s[0] > t0 and s[1] < t1]
    if not spans:
        return None, None
    return float(spans[0][0]), float(spans[-1][1])


def _estimate_gripper(grasp_pause, seat_pause, t_lift=None, t_seat=None):
    """Close in the middle of the grasp skill's half of the grasp dwell, open
    in the middle of the release skill's half of the release dwell (s)."""
    g0, g1 = grasp_pause[0], min(grasp_pause[1], t_lift) if t_lift is not None else grasp_pause[1]
    r0, r1 = max(seat_pause[0], t_seat) if t_seat is not None else seat_pause[0], seat_pause[1]
    return g0 + 0.25 * (g1 - g0), r0 + 0.75 * (r1 - r0)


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
        bounds = _auto_boundaries(cropped, d, motion, settings, events)
        intervals = _intervals(bounds, crop, SEQUENCE[:len(bounds) + 1], settings.min_skill_s, demo.t)
    except _Fallback as exc:
        return _generic(demo, crop, "auto", str(exc), events)
    close, open_ = _gripper_edges(demo, crop.t_start, crop.t_end)
    source = "signal"
    if close is None:
        close, open_ = _estimate_gripper(events["grasp_pause"], events["seat_pause"], events["t_lift"],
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
    except _Fallback as exc:
        return _generic(demo, crop, "pauses", str(exc), events)
    close, open_ = _gripper_edges(demo, crop.t_start, crop.t_end)
    source = "signal"
    if close is None:
        close, open_ = _estimate_gripper(res.pauses[1], res.pauses[3])
        source = "pauses"
    return Segmentation("pauses", intervals, close, open_, source, None, crop, events)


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


__all__ = ["SEQUENCE", "GENERIC", "METHODS", "SegmentationSettings", "SkillInterval", "Segmentation",
           "distances", "segment", "segment_auto", "segment_pauses", "DEVICE"]
