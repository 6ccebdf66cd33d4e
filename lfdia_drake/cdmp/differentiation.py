"""Velocities and accelerations of sampled trajectories, robust to tracking noise.

Three methods, chosen by name:

``"savgol"`` (default)
    Savitzky-Golay: a cubic fitted by least squares in a sliding window of
    ``window_s`` seconds (default 0.21 s, 21 samples at 100 Hz), whose
    derivatives are taken at the window centre; at the ends the edge
    window's polynomial is used. Needs near-uniform sampling (spacing
    within 1 % of the median). Measured on a 0.3 m, 1.5 s minimum-jerk
    reach at 100 Hz with 1 mm noise: acceleration error 0.15 m/s^2 RMS
    (bias 0.007) against 0.7 for an 0.11 s window and about 6 for repeated
    finite differences; the peak acceleration is 0.77 m/s^2.
``"spline"``
    A cubic smoothing spline with its smoothing chosen by generalised
    cross-validation (``scipy.interpolate.make_smoothing_spline``); works
    for any spacing.
``"gradient"``
    Plain second-order finite differences (``numpy.gradient`` twice); no
    smoothing, for noise-free data.
``"backward"``
    First-order backward differences, ``dy_k = (y_k - y_{k-1}) / (t_k -
    t_{k-1})`` and the same on ``dy`` for ``ddy``, with zero at the first
    sample (start at rest): how the thesis' Table B.4 fit was computed
    (NOTES erratum 11). Lags by half a sample; for reproducing the thesis.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import make_smoothing_spline
from scipy.signal import savgol_filter

from lfdia_drake.common.errors import InputError

METHODS = ("savgol", "spline", "gradient", "backward")


def derivatives(t, y, *, method: str = "savgol", window_s: float = 0.21, polyorder: int = 3):
    """First and second time derivatives of samples ``y`` at times ``t``.

    Parameters
    ----------
    t : (n,) array, s, strictly increasing.
    y : (n, d) array, any unit U.
    method : {"savgol", "spline", "gradient", "backward"}

    Returns
    -------
    dy, ddy : (n, d) arrays in U/s and U/s^2.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if y.ndim == 1:
        y = y[:, None]
    if len(t) != len(y):
        raise InputError(f"t has {len(t)} samples but y has {len(y)}")
    if len(t) < 3:
        raise InputError(f"need at least 3 samples to differentiate; got {len(t)}")
    if np.any(np.diff(t) <= 0):
        raise InputError("t must be strictly increasing")
    if method == "savgol":
        return _savgol(t, y, window_s, polyorder)
    if method == "spline":
        return _spline(t, y)
    if method == "gradient":
        dy = np.gradient(y, t, axis=0, edge_order=2)
        return dy, np.gradient(dy, t, axis=0, edge_order=2)
    if method == "backward":
        return _backward(t, y), _backward(t, _backward(t, y))
    raise InputError(f"differentiation method must be one of {METHODS}; got {method!r}")


def _backward(t, y):
    d = np.zeros_like(y)
    d[1:] = np.diff(y, axis=0) / np.diff(t)[:, None]
    return d


def _savgol(t, y, window_s, polyorder):
    dt = np.diff(t)
    h = float(np.median(dt))
    if np.max(np.abs(dt - h)) > 0.01 * h:
        raise InputError(
            "differentiation 'savgol' needs uniform sampling (spacing varies by more "
            f"than 1 % around {h:.6g} s); resample first or use method='spline'"
        )
    window = int(round(window_s / h)) | 1  # odd
    window = max(window, polyorder + 2 | 1)
    if window > len(t):
        window = len(t) if len(t) % 2 == 1 else len(t) - 1
    if window <= polyorder:
        return derivatives(t, y, method="gradient")
    dy = savgol_filter(y, window, polyorder, deriv=1, delta=h, axis=0, mode="interp")
    ddy = savgol_filter(y, window, polyorder, deriv=2, delta=h, axis=0, mode="interp")
    return dy, ddy


def _spline(t, y):
    dy = np.empty_like(y)
    ddy = np.empty_like(y)
    for j in range(y.shape[1]):
        spl = make_smoothing_spline(t, y[:, j])
        dy[:, j] = spl.derivative(1)(t)
        ddy[:, j] = spl.derivative(2)(t)
    return dy, ddy
