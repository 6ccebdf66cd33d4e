"""Checks of numeric arguments shared by the layers: one message per rule."""

from __future__ import annotations

import numpy as np

from lfdia_drake.common.errors import InputError


def check_positive(value, *, name: str) -> float:
    """``float(value)`` if finite and > 0, else InputError naming ``name``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number; got {show(value)}") from None
    if not np.isfinite(v) or v <= 0.0:
        raise InputError(f"{name} must be finite and > 0; got {show(value)}")
    return v


def gain6(value, *, name: str, positive: bool) -> np.ndarray:
    """A per-dimension gain (6,) (3 translational, then 3 rotational) from a
    scalar, a (translation, rotation) pair or 6 values.

    InputError naming ``name`` unless every value is finite and > 0
    (``positive``) or >= 0.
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
