"""Checks of numeric arguments shared by the layers: one message per rule."""

from __future__ import annotations

import math

import numpy as np

from lfdia_drake.common.errors import InputError


def check_positive(value, *, name: str) -> float:
    """``float(value)`` if finite and > 0, else InputError naming ``name``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number; got {show(value)}") from None
    if not math.isfinite(v) or v <= 0.0:  # math, not NumPy: this runs at every control step
        raise InputError(f"{name} must be finite and > 0; got {show(value)}")
    return v


def gain6(value, *, name: str, positive: bool, maximum: float | None = None, limit: str = "") -> np.ndarray:
    """A per-dimension gain (6,) (3 translational, then 3 rotational) from a
    scalar, a (translation, rotation) pair or 6 values.

    InputError naming ``name`` unless every value is finite and > 0
    (``positive``) or >= 0, and at most ``maximum`` if given (``limit`` names the constant).
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be numbers; got {show(value)}") from None
    if arr.ndim == 0:
        arr = np.full(6, float(arr))
    elif arr.shape == (2,):
        arr = np.repeat(arr, 3)
    bound = "> 0" if positive else ">= 0"
    if arr.shape != (6,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0 if positive else arr < 0):
        raise InputError(f"{name} must be {bound} as a scalar, (translation, rotation) or 6 values; got {show(value)}")
    if maximum is not None and np.any(arr > maximum):
        raise InputError(f"{name} must be at most {maximum:g}{f' ({limit})' if limit else ''}; got {show(value)}")
    return arr.copy()


def show(value) -> str:
    """``repr`` of a value for an error message, NumPy scalars and arrays shown
    as plain Python (``4.0``, not ``np.float64(4.0)``)."""
    if isinstance(value, np.generic):
        value = value.item()
    elif isinstance(value, np.ndarray):
        value = value.tolist()
    elif isinstance(value, (list, tuple)) and any(isinstance(v, np.generic) for v in value):
        value = type(value)(v.item() if isinstance(v, np.generic) else v for v in value)
    return repr(value)


# Named limits of the values a file or flag may hold: far beyond any UR5e
# task, close enough that a typo (1e12 for 1e2) is refused with its name
# instead of overflowing (or asking for gigabytes) later.
#: Largest coordinate of a position, m (the workcell is a few metres across).
MAX_POSITION_M = 100.0
#: Largest duration (tau, demonstration length, gap), s.
MAX_DURATION_S = 3600.0
#: Largest sample or control rate, Hz.
MAX_RATE_HZ = 10_000.0
#: Largest speed-up or slow-down factor of a synthetic demonstration.
MAX_SPEED_FACTOR = 100.0
#: Largest CDMP stiffness K, 1/s^2 (the reference is 70; above 1e5 the exact
#: discretisation of the 2 ms rollout overflows and every reproduction is over the UR5e's speeds).
MAX_STIFFNESS = 1.0e5
#: Largest CDMP damping D, 1/s (2 sqrt(MAX_STIFFNESS) is about 632).
MAX_DAMPING = 1.0e3
#: Largest yaw of a placement, deg (two turns either way).
MAX_YAW_DEG = 720.0


def check_in_range(value, *, name: str, low: float, high: float, unit: str = "", limit: str = "") -> float:
    """``float(value)`` if finite and in [low, high], else InputError naming ``name`` (and ``limit``, the
    constant that sets the bound)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number; got {show(value)}") from None
    if not (np.isfinite(v) and low <= v <= high):
        why = f" ({limit})" if limit else ""
        raise InputError(f"{name} must be finite and in [{low:g}, {high:g}]{unit and ' ' + unit}{why}; "
                         f"got {show(value)}")
    return v


def check_position(p, *, name: str) -> np.ndarray:
    """A (3,) position, m, each coordinate finite and within +-MAX_POSITION_M; InputError naming ``name``."""
    arr = np.asarray(p, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)) or np.any(np.abs(arr) > MAX_POSITION_M):
        raise InputError(f"{name} must be 3 finite values within +-{MAX_POSITION_M:g} m (MAX_POSITION_M); "
                         f"got {show(arr)}")
    return arr
