"""The distance rules of thesis Section 4.3.2 (Table 4.3, Fig. 4.5) behind
:func:`lfdia_drake.mtm.segmentation.segment_auto`, and the gripper instants.

Every function takes the (cropped) demonstration, the smoothed distances of
:func:`distances`, the device's :class:`~lfdia_drake.mtm.pauses.Motion`
and the :class:`~lfdia_drake.mtm.segmentation.SegmentationSettings`; a rule that
cannot be met raises :class:`Fallback` with the reason, which the segmenter
turns into one generic skill and a warning.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import savgol_filter

from lfdia_drake.common.errors import SegmentationError
from lfdia_drake.demonstration.motion_signals import body_motion, runs, savgol_window
from lfdia_drake.mtm.pauses import mid, pauses, rest_around, slowest_instant

WORKPIECE, ASSEMBLY = "workpiece", "assembly_point"


def _smooth(demo, values, window_s):
    dt = float(np.median(np.diff(demo.t)))
    w = savgol_window(len(values), dt, window_s)
    return savgol_filter(values, w, 2, axis=0, mode="interp") if w >= 5 else np.asarray(values, float)


def distances(demo, window_s: float = 0.5) -> dict:
    """Smoothed distances (n,) m of Table 4.3: ``device_workpiece``,
    ``workpiece_initial``, ``workpiece_final``, ``workpiece_assembly``,
    ``device_assembly``; initial/final = mean of the first/last 0.2 s."""
    for body in (WORKPIECE, ASSEMBLY):
        if body not in demo.bodies:
            raise SegmentationError(
                f"segmentation 'auto' needs the bodies '{WORKPIECE}' and '{ASSEMBLY}'; body '{body}' is "
                f"missing (bodies: {', '.join(demo.bodies)}); use segmentation 'pauses' or 'none'")
    w = window_s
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


class Fallback(Exception):
    """Internal: the expected sequence was not found (message says why)."""


def _workpiece_span(demo, d, settings):
    """Latest initial state ``t_lift`` and earliest final state ``t_seat`` of the
    workpiece (s): where its smoothed distance from its initial (final) position
    last (first) is within the rest limit, around its first (last) sample more
    than ``moved_m`` away."""
    t = demo.t
    moved = np.flatnonzero(d["workpiece_initial"] > settings.moved_m)
    if len(moved) == 0:
        raise Fallback(f"the workpiece never moves more than moved_m = {settings.moved_m:g} m "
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
        raise Fallback(f"the workpiece is still moving at the end of the demonstration (t = {t[-1]:.2f} s): "
                        "it is never placed")
    carried = d["device_workpiece"][(t >= t_lift) & (t <= t_seat)]
    if carried.max() - carried.min() > settings.carry_tolerance_m:
        raise Fallback(f"the device-workpiece distance varies by {carried.max() - carried.min():.3f} m while "
                        f"the workpiece moves (carry_tolerance_m = {settings.carry_tolerance_m:g} m): "
                        "the device does not carry it")
    if d["workpiece_assembly"][-1] >= settings.assembly_proximity_m:
        raise Fallback(f"the workpiece ends {d['workpiece_assembly'][-1]:.3f} m from the assembly point, outside "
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


def auto_boundaries(demo, d, motion, settings, events):
    t = demo.t
    t_lift, t_seat = _workpiece_span(demo, d, settings)
    ps = pauses(motion, min_duration_s=settings.min_dwell_pause_s)
    grasp_pause = (_pause_containing(ps, t_lift, which="ends_by")
                   or rest_around(motion, t_lift - settings.dwell_probe_s))
    seat_pause = (_pause_containing(ps, t_seat, which="ends_after")
                  or rest_around(motion, t_seat + settings.dwell_probe_s))
    if grasp_pause is None or seat_pause is None:
        raise Fallback("the device does not rest at the workpiece before it moves or at the assembly point "
                        "after it is placed")
    t_near_w = _last_entry(t, d["device_workpiece"], settings.workpiece_proximity_m, grasp_pause[0])
    t_near_a = _last_entry(t, d["workpiece_assembly"], settings.assembly_proximity_m, seat_pause[0])
    if t_near_w is None or t_near_a is None:
        what = "device to the workpiece" if t_near_w is None else "workpiece to the assembly point"
        raise Fallback(f"the {what} is not within its proximity threshold when it comes to rest")
    b_grasp = _boundary_between(motion, ps, t_near_w, grasp_pause[0])
    b_position = _boundary_between(motion, ps, t_near_a, seat_pause[0])
    bounds = [b_grasp, mid(grasp_pause), b_position, mid(seat_pause)]
    t_exit = _first_exit(t, d["device_assembly"], settings.assembly_proximity_m, seat_pause[1])
    if t_exit is not None:
        bounds.append(_boundary_between(motion, ps, seat_pause[1], t_exit))
    events.update(t_lift=t_lift, t_seat=t_seat, grasp_pause=grasp_pause, seat_pause=seat_pause,
                  device_near_workpiece=t_near_w, workpiece_near_assembly=t_near_a, device_leaves_assembly=t_exit)
    return bounds


def gripper_edges(demo, t0, t1):
    """First close (rising through 0.5) and last open edge in ``[t0, t1]``, s."""
    if demo.gripper is None:
        return None, None
    closed = demo.gripper >= 0.5
    spans = [(demo.t[a], demo.t[b]) for a, b in runs(closed)]
    spans = [s for s in spans if s[0] > t0 and s[1] < t1]
    if not spans:
        return None, None
    return float(spans[0][0]), float(spans[-1][1])


def estimate_gripper(grasp_pause, seat_pause, t_lift=None, t_seat=None):
    """Close in the middle of the grasp skill's half of the grasp dwell, open
    in the middle of the release skill's half of the release dwell (s)."""
    g0, g1 = grasp_pause[0], min(grasp_pause[1], t_lift) if t_lift is not None else grasp_pause[1]
    r0, r1 = max(seat_pause[0], t_seat) if t_seat is not None else seat_pause[0], seat_pause[1]
    return g0 + 0.25 * (g1 - g0), r0 + 0.75 * (r1 - r0)
