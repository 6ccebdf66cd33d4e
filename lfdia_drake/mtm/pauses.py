"""Pauses of a tracked body, and segmentation by pauses.

Stillness (:mod:`lfdia_drake.demonstration.motion_signals`): a body is *still* at a sample when its smoothed translational speed and its
smoothed angular speed are both below their thresholds. Speeds are the
first derivative of a quadratic Savitzky-Golay fit over ``window_s``; the
thresholds adapt to the tracking noise: ``max(floor, noise_factor * sigma_v)``
where ``sigma_v`` is the standard deviation per axis that the noise alone
gives the smoothed speed (noise level estimated from second differences,
robustly). A *pause* is a maximal run of still samples lasting at least
``min_duration_s``; runs separated by less than ``merge_gap_s`` are merged.

Detection lags the true start and end of a rest by the time the motion
takes to exceed the threshold; for the rest-to-rest (minimum-jerk) motions
of a human hand the lags at both ends of a pause are similar, so the middle
of a detected pause is a good estimate of the middle of the true one.

:func:`segment_by_pauses` is the kinaesthetic segmentation of thesis
Section 4.4: the operator marks each transition between skills by briefly
stopping.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import find_peaks

from lfdia_drake.demonstration.motion_signals import Motion, StillnessSettings, body_motion, runs  # noqa: F401


def rest_around(motion: Motion, t_ref: float):
    """The pause (t0, t1) in s of the body resting at instant ``t_ref`` (s), found by
    distance from the rest position (see :func:`_refine`); None if it moves then."""
    i = int(np.clip(np.searchsorted(motion.t, t_ref), 0, len(motion.t) - 1))
    r = _refine(motion, i, i)
    return None if r is None else (float(motion.t[r[0]]), float(motion.t[r[1]]))


def _refine(motion: Motion, i0: int, i1: int, iterations: int = 3) -> tuple:
    """Grow or shrink a still run ``[i0, i1]`` to the samples whose smoothed
    position lies within ``rest_limit_m`` of the run's mean rest position.

    The speed threshold admits the slow ends of the motions around a pause
    and they are not alike (a long move starts more slowly than a short
    grasp ends), so pauses from speeds alone are lopsided; distance from the
    rest position treats both ends alike.
    """
    p, r, n = motion.smooth, motion.smooth_rotation, len(motion.t)
    core = (i0 + (i1 - i0) // 4, i1 - (i1 - i0) // 4)
    rest = np.median(p[core[0]:core[1] + 1], axis=0)
    rest_r = np.median(r[core[0]:core[1] + 1], axis=0)
    for _ in range(iterations):
        near = ((np.linalg.norm(p - rest, axis=1) <= motion.rest_limit_m)
                & (np.linalg.norm(r - rest_r, axis=1) <= motion.rest_limit_rad))
        c = (core[0] + core[1]) // 2
        if not near[c]:
            return None
        a, b = c, c
        while a > 0 and near[a - 1]:
            a -= 1
        while b < n - 1 and near[b + 1]:
            b += 1
        rest, rest_r = p[a:b + 1].mean(axis=0), r[a:b + 1].mean(axis=0)
    return a, b


def pauses(motion: Motion, *, min_duration_s: float, merge_gap_s: float = 0.1, t_from=None, t_to=None) -> list:
    """Pauses ``[(t_start, t_end)]`` in s of a body, optionally within ``[t_from, t_to]``.

    Still runs (speed below threshold) closer than ``merge_gap_s`` are
    merged; each is then refined by the distance from its rest position
    (:func:`_refine`) and overlapping results are merged. Pauses that touch
    the ends of the series are kept (clipped to the window).
    """
    t = motion.t
    cores = []
    for i0, i1 in runs(motion.still):
        if cores and t[i0] - t[cores[-1][1]] < merge_gap_s:
            cores[-1] = (cores[-1][0], i1)
        else:
            cores.append((i0, i1))
    refined = []
    for i0, i1 in cores:
        r = _refine(motion, i0, i1)
        if r is None:
            continue
        if refined and t[r[0]] - t[refined[-1][1]] < merge_gap_s:
            refined[-1] = (refined[-1][0], max(r[1], refined[-1][1]))
        else:
            refined.append(r)
    lo = -np.inf if t_from is None else t_from
    hi = np.inf if t_to is None else t_to
    out = []
    for i0, i1 in refined:
        a, b = max(t[i0], lo), min(t[i1], hi)
        if b - a >= min_duration_s:
            out.append((float(a), float(b)))
    return out


def slowest_instant(motion: Motion, t_from: float, t_to: float) -> float:
    """Time (s) of the most prominent speed minimum strictly inside ``(t_from, t_to)``.

    A short stop that the smoothing hides still leaves a dip in the smoothed
    speed; the dip with the largest prominence (its depth below the lower of
    the highest speeds on either side within the window) is taken, so the
    slow ends of the window itself do not count. Without a dip: the middle.
    """
    inside = np.flatnonzero((motion.t > t_from) & (motion.t < t_to))
    if len(inside) < 3:
        return 0.5 * (t_from + t_to)
    v = motion.speed[inside]
    dips, props = find_peaks(-v, prominence=0.0)
    if len(dips) == 0:
        return 0.5 * (t_from + t_to)
    return float(motion.t[inside[dips[np.argmax(props["prominences"])]]])


def mid(span) -> float:
    return 0.5 * (span[0] + span[1])


@dataclass(frozen=True)
class PauseResult:
    """Transitions found by :func:`segment_by_pauses`.

    ``boundaries`` (k,) s: middles of the marking pauses; ``pauses`` the
    pauses used [(t0, t1)] s; ``all_pauses`` every pause found; ``reason``
    None when the count fits, else why it does not.
    """

    boundaries: list
    pauses: list
    all_pauses: list
    reason: str | None


def segment_by_pauses(motion: Motion, t_start: float, t_end: float, *, min_pause_s: float,
                      expected=(5, 4)) -> PauseResult:
    """Transitions marked by stops of the device between ``t_start`` and ``t_end`` (s).

    Pauses touching the ends of the window (the rests before and after the
    demonstration) are ignored. ``expected``: accepted numbers of marking
    pauses (5 for reach .. release, reach; 4 without the final reach).
    """
    found = [p for p in pauses(motion, min_duration_s=min_pause_s, t_from=t_start, t_to=t_end)
             if p[0] > t_start and p[1] < t_end]
    if len(found) not in expected:
        reason = (f"found {len(found)} pause(s) of at least min_pause_s = {min_pause_s:g} s "
                  f"(expected {' or '.join(str(e) for e in expected)})")
        return PauseResult([], [], found, reason)
    return PauseResult([mid(p) for p in found], found, found, None)
