"""Validation of demonstration arrays, shared by the constructors and the CSV reader.

Every check raises :class:`~lfdia_drake.common.errors.DemonstrationError` naming the
file (if any), the 1-based data row and the column of the first bad value.
``rows`` maps sample indices to file rows (default: sample index + 1).

Quaternion norm thresholds:

* ``|norm - 1| <= QUAT_NORM_EXACT`` (1e-6): accepted as is; this covers the
  rounding of the file format (9 significant digits);
* ``QUAT_NORM_EXACT < |norm - 1| <= QUAT_NORM_WARN`` (1e-2): normalised, with
  one :class:`~lfdia_drake.common.errors.LfdiaWarning` per body, when ``lenient``
  (file reader, ``Demonstration.from_arrays``); an error otherwise;
* larger: an error.
"""

from __future__ import annotations

import warnings

import numpy as np

from lfdia_drake.common.errors import DemonstrationError, LfdiaWarning
from lfdia_drake.common.rotations import NORMALIZE_NORM_TOL, UNIT_NORM_TOL

QUAT_NORM_EXACT = UNIT_NORM_TOL
QUAT_NORM_WARN = NORMALIZE_NORM_TOL


def check_quaternion_norms(q, *, body: str, path=None, rows=None, lenient: bool = False) -> np.ndarray:
    """Check (and if ``lenient``, repair) the norms of a quaternion series.

    Parameters
    ----------
    q : array_like, shape (n, 4)
        Quaternions (w, x, y, z).
    body : str
        Body name, used in messages.
    path : str or Path, optional
        File name for messages.
    rows : array_like of int, shape (n,), optional
        1-based file row of each sample (default ``1..n``).
    lenient : bool
        If True, norms within ``QUAT_NORM_WARN`` of 1 are normalised with a
        warning; if False only ``QUAT_NORM_EXACT`` is tolerated.

    Returns
    -------
    ndarray, shape (n, 4)
        Quaternions, normalised where their norm was off by more than
        ``QUAT_NORM_EXACT``.
    """
    q = np.array(q, dtype=float)
    dev = np.abs(np.linalg.norm(q, axis=1) - 1.0)
    limit = QUAT_NORM_WARN if lenient else QUAT_NORM_EXACT
    bad = dev > limit
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        row = i + 1 if rows is None else int(rows[i])
        hint = "" if lenient else " (use Demonstration.from_arrays to normalise small errors)"
        raise DemonstrationError(
            f"quaternion ({body}.qw, {body}.qx, {body}.qy, {body}.qz) has norm "
            f"{np.linalg.norm(q[i]):.6g}, more than {limit:g} from 1{hint}",
            path=path, row=row, column=f"{body}.qw",
        )
    off = dev > QUAT_NORM_EXACT
    if np.any(off):
        warnings.warn(
            f"{'file ' + str(path) + ': ' if path else ''}body '{body}': {int(off.sum())} "
            f"quaternion(s) normalised (largest |norm - 1| = {dev.max():.3g})",
            LfdiaWarning, stacklevel=3,
        )
        q[off] /= np.linalg.norm(q[off], axis=1, keepdims=True)
    return q

def check_finite(a: np.ndarray, columns, *, path=None, rows=None) -> None:
    """Raise naming row and column of the first NaN/inf in a (n, k) array."""
    bad = ~np.isfinite(a)
    if np.any(bad):
        i, j = (int(v) for v in np.argwhere(bad)[0])
        row = i + 1 if rows is None else int(rows[i])
        raise DemonstrationError(f"value {a[i, j]} is not finite", path=path, row=row, column=columns[j])


def check_times(t: np.ndarray, *, path=None, rows=None) -> None:
    """Raise naming the row where ``t`` (s) stops increasing strictly."""
    bad = np.diff(t) <= 0.0
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0]) + 1
        row = i + 1 if rows is None else int(rows[i])
        what = "duplicates" if t[i] == t[i - 1] else "is smaller than"
        raise DemonstrationError(
            f"time {t[i]!r} s {what} the previous time {t[i - 1]!r} s; times must increase strictly",
            path=path, row=row, column="t")


def check_gripper(g, n: int, *, path=None, rows=None) -> np.ndarray:
    """Gripper series as float (n,) in [0, 1], or raise naming the row."""
    g = np.array(g, dtype=float)
    if g.shape != (n,):
        raise DemonstrationError(f"gripper must have shape ({n},); got {g.shape}", path=path)
    check_finite(g[:, None], ["gripper"], path=path, rows=rows)
    bad = (g < 0.0) | (g > 1.0)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        row = i + 1 if rows is None else int(rows[i])
        raise DemonstrationError(f"gripper value {g[i]!r} is outside [0, 1]", path=path, row=row, column="gripper")
    return g
