"""Stillness of a tracked body: smoothed speeds and still runs.

A body is *still* at a sample when its smoothed translational speed and its
smoothed angular speed are both below their thresholds. Speeds are the
first derivative of a quadratic Savitzky-Golay fit over ``window_s``; the
thresholds adapt to the tracking noise: ``max(floor, noise_factor * sigma_v)``
where ``sigma_v`` is the standard deviation per axis that the noise alone
gives the smoothed speed (noise level estimated from second differences,
robustly). Cropping (:mod:`lfdia_drake.demonstration.processing`), the
learning of skill rests and segmentation by pauses
(:mod:`lfdia_drake.mtm.pauses`) all read motion through these functions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import savgol_coeffs, savgol_filter

from lfdia_drake.common import rotations as rot
from lfdia_drake.common.errors import InputError


@dataclass(frozen=True)
class StillnessSettings:
    """Thresholds of stillness detection (SI units).

    Attributes
    ----------
    window_s : float
        Savitzky-Golay window of the smoothed speeds, s.
    speed_floor_m_s : float
        Smallest translational speed threshold, m/s.
    angular_floor_rad_s : float
        Smallest angular speed threshold, rad/s.
    noise_factor : float
        Threshold in units of the noise-only speed std per axis.
    merge_gap_s : float
        Still runs separated by a gap shorter than this are merged, s.
    rest_sigmas : float
        A body rests at a pose while its smoothed position stays within
        ``rest_sigmas * sqrt(3)`` noise stds (of a smoothed coordinate) of
        it; this refines the ends of pauses (see :func:`pauses`).
    """

    window_s: float = 0.5
    speed_floor_m_s: float = 0.002
    angular_floor_rad_s: float = 0.02
    noise_factor: float = 4.5
    merge_gap_s: float = 0.1
    rest_sigmas: float = 3.0


@dataclass(frozen=True)
class Motion:
    """Smoothed speeds of one body and the stillness mask.

    ``t`` (n,) s; ``speed`` (n,) m/s; ``angular_speed`` (n,) rad/s;
    ``still`` (n,) bool; ``speed_threshold`` m/s and
    ``angular_threshold`` rad/s in effect; ``noise_m`` estimated position
    noise std per axis, m; ``smooth`` (n, 3) smoothed positions, m;
    ``smooth_rotation`` (n, 3) smoothed integrated rotation, rad;
    ``rest_limit_m`` (m) and ``rest_limit_rad`` (rad): largest distance of a
    smoothed position (rotation) from a rest pose that still counts as
    resting there.
    """

    t: np.ndarray
    speed: np.ndarray
    angular_speed: np.ndarray
    still: np.ndarray
    speed_threshold: float
    angular_threshold: float
    noise_m: float
    smooth: np.ndarray
    smooth_rotation: np.ndarray
    rest_limit_m: float
    rest_limit_rad: float


def noise_std(values: np.ndarray) -> float:
    """Robust white-noise std per column of samples (n, d), largest over columns.

    From the median absolute second difference (``Var(d2) = 6 sigma^2`` for
    white noise); smooth motion contributes little at tracker rates.
    """
    values = np.asarray(values, float)
    if len(values) < 5:
        return 0.0
    d2 = np.diff(values, n=2, axis=0)
    mad = np.median(np.abs(d2 - np.median(d2, axis=0)), axis=0)
    return float(np.max(1.4826 * mad / np.sqrt(6.0)))


def integrated_rotation(quaternions) -> np.ndarray:
    """Cumulative sum (n, 3) rad of the world-frame rotation vectors between
    consecutive samples: its time derivative is the angular velocity, with no
    wrap-around however far the body turns."""
    q = np.asarray(quaternions, float)
    steps = rot.orientation_error(q[1:], q[:-1])
    return np.vstack([np.zeros(3), np.cumsum(steps, axis=0)])


def savgol_window(n_samples: int, dt: float, window_s: float) -> int:
    """Odd Savitzky-Golay window (samples) closest to ``window_s`` (s) at
    spacing ``dt`` (s): at least 5, at most the series' length (made odd)."""
    w = max(5, int(round(window_s / dt)) | 1)
    return min(w, n_samples if n_samples % 2 else n_samples - 1)


def smoothed_rate(t, values, window_s: float) -> tuple:
    """Savitzky-Golay (quadratic) derivative of uniformly sampled ``values`` (n, d).

    Returns ``(rate (n, d) in units/s, gain)`` where ``gain`` is the noise
    amplification: rate noise std = gain * value noise std.
    """
    t = np.asarray(t, float)
    dt = float(np.median(np.diff(t)))
    w = savgol_window(len(t), dt, window_s)
    if w < 5:
        raise InputError(f"need at least 5 samples to estimate speeds; got {len(t)}")
    rate = savgol_filter(values, w, 2, deriv=1, delta=dt, axis=0, mode="interp")
    return rate, float(np.linalg.norm(savgol_coeffs(w, 2, deriv=1, delta=dt)))


def smoothed(t, values, window_s: float) -> tuple:
    """Savitzky-Golay (quadratic) smoothing of ``values`` (n, d) and its noise gain."""
    dt = float(np.median(np.diff(np.asarray(t, float))))
    w = savgol_window(len(values), dt, window_s)
    return (savgol_filter(values, w, 2, axis=0, mode="interp"), float(np.linalg.norm(savgol_coeffs(w, 2))))


def body_motion(t, positions, quaternions, settings: StillnessSettings = StillnessSettings()) -> Motion:
    """Smoothed speeds and stillness of one body (positions (n,3) m, quaternions (n,4))."""
    t = np.asarray(t, float)
    v, gain = smoothed_rate(t, positions, settings.window_s)
    rv = integrated_rotation(quaternions)
    w, _ = smoothed_rate(t, rv, settings.window_s)
    sigma_p, sigma_r = noise_std(positions), noise_std(rv)
    v_thr = max(settings.speed_floor_m_s, settings.noise_factor * gain * sigma_p)
    w_thr = max(settings.angular_floor_rad_s, settings.noise_factor * gain * sigma_r)
    speed, ang = np.linalg.norm(v, axis=1), np.linalg.norm(w, axis=1)
    still = (speed < v_thr) & (ang < w_thr)
    # The polynomial of the end windows extrapolates noise into the first and
    # last half-windows: take their flags from the first/last full window.
    half = min(savgol_window(len(t), float(np.median(np.diff(t))), settings.window_s) // 2, (len(t) - 1) // 2)
    if half > 0:
        still[:half], still[-half:] = still[half], still[-half - 1]
    smooth, s_gain = smoothed(t, positions, settings.window_s)
    smooth_r, _ = smoothed(t, rv, settings.window_s)
    k = settings.rest_sigmas * np.sqrt(3.0) * s_gain
    return Motion(t, speed, ang, still, v_thr, w_thr, sigma_p, smooth, smooth_r,
                  float(k * sigma_p + 1e-9), float(k * sigma_r + 1e-9))


def runs(mask: np.ndarray) -> list:
    """Index ranges ``[(i0, i1)]`` (inclusive) of the True runs of a boolean mask."""
    padded = np.concatenate([[False], np.asarray(mask, bool), [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2])]
