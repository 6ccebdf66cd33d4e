"""Demonstration processing of thesis Section 6.2: synchronise, crop, verify.

* :func:`synchronize` puts tracked series recorded on their own clocks (own
  rates, dropped samples) onto one uniform clock over the time all of them
  cover: positions are interpolated linearly, orientations on the shorter
  great arc, the gripper command is held (zero-order hold). A clock sample
  whose nearest source samples of a body are more than ``max_gap_s`` apart
  is marked not visible for that body.
* :func:`resample_uniform` does the same for a :class:`Demonstration`
  whose samples are not uniform (dropped rows) or hold lost-tracking
  samples (``visible`` False), which are treated as missing.
* :func:`motion_span` finds the first and last instants any body moves;
  :func:`crop_stationary` cuts the stationary intervals at start and end.
* :func:`plot_verification` draws each body's time series with the crop
  lines (thesis Fig. 6.4).

Stillness thresholds are those of
:class:`lfdia_drake.demonstration.motion_signals.StillnessSettings` (m/s, rad/s).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.signal import savgol_coeffs, savgol_filter

from lfdia_drake.common import rotations as rot
from lfdia_drake.demonstration.container import DEVICE, BodyTrajectory, Demonstration
from lfdia_drake.common.errors import DemonstrationError, InputError
from lfdia_drake.demonstration.motion_signals import StillnessSettings, body_motion, runs, savgol_window

UNIFORM_TOLERANCE = 0.01  # relative spread of sample spacings that counts as uniform


@dataclass(frozen=True)
class TrackedSeries:
    """One body as its tracker recorded it: ``t`` (n,) s strictly increasing,
    ``positions`` (n, 3) m, ``quaternions`` (n, 4) (w, x, y, z)."""

    t: np.ndarray
    positions: np.ndarray
    quaternions: np.ndarray


def slerp_series(t_src, q_src, t_new) -> np.ndarray:
    """Orientations (m, 4) at ``t_new`` interpolated on the shorter arc between
    the neighbouring source samples (held beyond the ends)."""
    t_src, t_new = np.asarray(t_src, float), np.asarray(t_new, float)
    q_src = rot.make_continuous(np.asarray(q_src, float))
    if len(t_src) == 1:
        return np.repeat(q_src, len(t_new), axis=0)
    k = np.clip(np.searchsorted(t_src, t_new, side="right") - 1, 0, len(t_src) - 2)
    u = np.clip((t_new - t_src[k]) / (t_src[k + 1] - t_src[k]), 0.0, 1.0)
    return rot.slerp(q_src[k], q_src[k + 1], u)


def _interp_body(t_src, p_src, q_src, t_new, max_gap_s):
    p = np.stack([np.interp(t_new, t_src, p_src[:, j]) for j in range(3)], axis=1)
    q = slerp_series(t_src, q_src, t_new)
    k = np.clip(np.searchsorted(t_src, t_new, side="right") - 1, 0, len(t_src) - 1)
    k1 = np.minimum(k + 1, len(t_src) - 1)
    exact = np.isclose(t_src[k], t_new, rtol=0, atol=1e-9)
    gap = np.where(exact, 0.0, t_src[k1] - t_src[k])
    return p, q, gap <= max_gap_s


def _check_series(name, s: TrackedSeries):
    t = np.asarray(s.t, float)
    p = np.asarray(s.positions, float)
    q = np.asarray(s.quaternions, float)
    if t.ndim != 1 or len(t) < 2 or p.shape != (len(t), 3) or q.shape != (len(t), 4):
        raise InputError(f"series '{name}': need t (n,), positions (n, 3), quaternions (n, 4) with n >= 2; "
                         f"got {t.shape}, {p.shape}, {q.shape}")
    for label, arr in (("t", t), ("positions", p), ("quaternions", q)):
        if not np.all(np.isfinite(arr)):
            raise InputError(f"series '{name}': {label} has NaN or inf at sample "
                             f"{int(np.flatnonzero(~np.isfinite(arr.reshape(len(t), -1)).all(1))[0])}")
    if np.any(np.diff(t) <= 0):
        raise InputError(f"series '{name}': t must increase strictly (sample {int(np.argmax(np.diff(t) <= 0)) + 1})")
    return t, p, rot.normalize(q)


def synchronize(series: dict, *, rate=None, gripper=None, max_gap_s: float = 0.1, source=None) -> Demonstration:
    """Resample tracked series (and the gripper) onto one uniform clock.

    Parameters
    ----------
    series : dict of str to TrackedSeries
        Must contain ``"device"``.
    rate : float, optional
        Output rate, Hz; default the highest median rate of the series.
    gripper : (t (k,), values (k,)), optional
        Gripper command in [0, 1] on its own clock; held between samples.
    max_gap_s : float
        Source gaps longer than this (s) mark the samples inside not visible.

    Returns
    -------
    Demonstration
        Times from the latest first sample to the earliest last sample.
    """
    if DEVICE not in series:
        raise InputError(f"series must contain '{DEVICE}'; got {', '.join(series) or 'none'}")
    checked = {name: _check_series(name, s) for name, s in series.items()}
    if rate is None:
        rate = max(1.0 / np.median(np.diff(t)) for t, _, _ in checked.values())
    if not (np.isfinite(rate) and rate > 0):
        raise InputError(f"rate must be > 0 Hz; got {rate}")
    t0 = max(t[0] for t, _, _ in checked.values())
    t1 = min(t[-1] for t, _, _ in checked.values())
    if t1 <= t0:
        raise InputError(f"the series share no time span (latest start {t0:g} s, earliest end {t1:g} s)")
    t_new = t0 + np.arange(int(np.floor((t1 - t0) * rate + 1e-9)) + 1) / rate
    bodies = {}
    for name, (t, p, q) in checked.items():
        pn, qn, vis = _interp_body(t, p, q, t_new, max_gap_s)
        bodies[name] = BodyTrajectory(pn, qn, None if vis.all() else vis, name=name)
    grip = None
    if gripper is not None:
        tg, g = (np.asarray(a, float) for a in gripper)
        k = np.clip(np.searchsorted(tg, t_new, side="right") - 1, 0, len(tg) - 1)
        grip = g[k]
    return Demonstration(t_new, bodies, grip, source)


def is_uniform(t) -> bool:
    """True if the sample spacings of ``t`` (s) are within 1 % of their median."""
    dt = np.diff(np.asarray(t, float))
    return len(dt) == 0 or bool(np.max(np.abs(dt - np.median(dt))) <= UNIFORM_TOLERANCE * np.median(dt))


def resample_uniform(demo: Demonstration, *, rate=None, max_gap_s: float = 0.1) -> Demonstration:
    """``demo`` on a uniform clock at ``rate`` (Hz, default its median rate).

    Samples a body's ``visible`` flags mark as lost are dropped before the
    interpolation. Returns ``demo`` itself if it is uniform and fully visible.
    """
    lost = any(b.visible is not None and not b.visible.all() for b in demo.bodies.values())
    if is_uniform(demo.t) and not lost and rate is None:
        return demo
    series = {}
    for name, b in demo.bodies.items():
        keep = np.ones(demo.n_samples, bool) if b.visible is None else b.visible
        if keep.sum() < 2:
            raise DemonstrationError(f"body '{name}' is visible in fewer than 2 samples", path=demo.source)
        series[name] = TrackedSeries(demo.t[keep], b.positions[keep], b.quaternions[keep])
    grip = None if demo.gripper is None else (demo.t, demo.gripper)
    return synchronize(series, rate=rate or demo.sample_rate, gripper=grip, max_gap_s=max_gap_s,
                       source=demo.source)


@dataclass(frozen=True)
class Crop:
    """Motion span of a demonstration: ``t_start``, ``t_end`` (s, file clock);
    per-body spans ``bodies`` {name: (t0, t1) or None if the body never moves}."""

    t_start: float
    t_end: float
    bodies: dict = field(default_factory=dict)


def motion_span(demo: Demonstration, settings: StillnessSettings = StillnessSettings(), *,
                min_motion_s: float = 0.1, onset_sigmas: float = 3.0) -> Crop:
    """First and last instants (s) at which any tracked body moves.

    A body moves where it is not still (see
    :mod:`lfdia_drake.demonstration.motion_signals`) for at least ``min_motion_s``.
    Speed thresholds detect a gentle (minimum-jerk) start late, so each
    detected start is moved back to the last sample whose smoothed position
    is within ``onset_sigmas`` noise standard deviations (of the smoothed
    position) of the mean pose of the preceding rest; the end likewise
    forward. For a hand at tracker noise of 0.5 mm this places the crop
    where the body has moved less than about 0.3 mm from its rest.

    Raises
    ------
    DemonstrationError
        If no body moves.
    """
    spans = {}
    for name, b in demo.bodies.items():
        m = body_motion(demo.t, b.positions, b.quaternions, settings)
        spans[name] = _moving_span(m, b.positions, settings, min_motion_s, onset_sigmas)
    moving = [s for s in spans.values() if s is not None]
    if not moving:
        raise DemonstrationError(
            "no tracked body moves (speeds stay below the stillness thresholds, e.g. "
            f"{settings.speed_floor_m_s:g} m/s); nothing to learn", path=demo.source)
    return Crop(min(s[0] for s in moving), max(s[1] for s in moving), spans)


def _moving_span(m, positions, settings, min_motion_s, onset_sigmas):
    long_runs = [(a, b) for a, b in runs(~m.still) if m.t[b] - m.t[a] >= min_motion_s]
    if not long_runs:
        return None
    dt = float(np.median(np.diff(m.t)))
    w = savgol_window(len(m.t), dt, settings.window_s)
    smooth = savgol_filter(positions, w, 2, axis=0, mode="interp")
    gain = float(np.linalg.norm(savgol_coeffs(w, 2)))  # noise std of a smoothed coordinate / raw std
    limit = onset_sigmas * m.noise_m * gain * np.sqrt(3.0) + 1e-12
    i0, i1 = long_runs[0][0], long_runs[-1][1]
    if i0 > 0:
        rest = smooth[:i0].mean(axis=0)
        while i0 > 0 and np.linalg.norm(smooth[i0] - rest) > limit:
            i0 -= 1
    if i1 < len(m.t) - 1:
        rest = smooth[i1 + 1:].mean(axis=0)
        while i1 < len(m.t) - 1 and np.linalg.norm(smooth[i1] - rest) > limit:
            i1 += 1
    return float(m.t[i0]), float(m.t[i1])


def crop_stationary(demo: Demonstration, crop: Crop | None = None, **kwargs) -> tuple:
    """``(cropped demonstration, crop)``: the samples within the motion span."""
    crop = motion_span(demo, **kwargs) if crop is None else crop
    return demo.slice_time(crop.t_start, crop.t_end), crop


def rest_pose(demo: Demonstration, body: str, t_from: float, t_to: float) -> tuple:
    """Mean pose ``(p (3,), q (4,))`` of a body over samples in ``[t_from, t_to]`` (s).

    Quaternions are averaged after sign alignment and renormalised (exact
    enough for the small spread of a body at rest). Falls back to the
    nearest sample if the window holds none.
    """
    b = demo.body(body)
    keep = np.flatnonzero((demo.t >= t_from) & (demo.t <= t_to))
    if len(keep) == 0:
        keep = np.array([int(np.argmin(np.abs(demo.t - 0.5 * (t_from + t_to))))])
    q = b.quaternions[keep]
    q = np.where((q @ q[0] < 0)[:, None], -q, q)
    return b.positions[keep].mean(axis=0), rot.normalize(q.mean(axis=0))


def plot_verification(demo: Demonstration, crop: Crop, path, *, title=None):
    """Each body's position and rotation over time with the crop lines (Fig. 6.4)."""
    from lfdia_drake.common.plotting import pyplot, save_figure

    plt = pyplot()
    names = list(demo.bodies)
    fig, axes = plt.subplots(len(names), 2, figsize=(12, 2.6 * len(names)), sharex=True, squeeze=False)
    for row, name in enumerate(names):
        b = demo.bodies[name]
        rv = np.degrees(rot.orientation_error(b.quaternions, np.broadcast_to(b.quaternions[0], b.quaternions.shape)))
        for j, axis in enumerate("xyz"):
            axes[row, 0].plot(demo.t, b.positions[:, j], label=axis)
            axes[row, 1].plot(demo.t, rv[:, j], label=axis)
        axes[row, 0].set_ylabel(f"{name}\nposition (m)")
        axes[row, 1].set_ylabel("rotation from start (deg)")
        for ax in axes[row]:
            for tc in (crop.t_start, crop.t_end):
                ax.axvline(tc, color="k", ls="--", lw=1)
    axes[0, 0].legend(loc="upper right")
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    fig.suptitle(title or f"demonstration (crop {crop.t_start:.2f} .. {crop.t_end:.2f} s)")
    return save_figure(fig, path)
