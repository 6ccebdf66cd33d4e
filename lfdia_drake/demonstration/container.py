"""Recorded demonstrations: tracked body poses over time, plus the gripper.

A :class:`Demonstration` holds the sample times ``t`` (s), one
:class:`BodyTrajectory` per tracked body (always ``"device"``, the
demonstration tool's TCP frame; for pick-and-place also ``"workpiece"`` and
``"assembly_point"``) and an optional gripper signal in [0, 1] (1 = closed).
Positions are in metres in the world frame of the scene, orientations are
unit quaternions (w, x, y, z) made sign-continuous on construction.

The CSV interchange format (spec NOTES.md, "Demonstration file format") is
read and written by :func:`lfdia_drake.demonstration.csv_format.read_demonstration` and
:func:`~lfdia_drake.demonstration.csv_format.write_demonstration`.

Quaternion norm thresholds (:mod:`lfdia_drake.demonstration.checks`; the
file reader and :meth:`Demonstration.from_arrays` are lenient):

* ``|norm - 1| <= QUAT_NORM_EXACT`` (1e-6): accepted as is; this covers the
  rounding of the file format (9 significant digits);
* ``QUAT_NORM_EXACT < |norm - 1| <= QUAT_NORM_WARN`` (1e-2): normalised, with
  one :class:`~lfdia_drake.common.errors.LfdiaWarning` per body;
* larger: :class:`~lfdia_drake.common.errors.DemonstrationError` naming the row.

The plain constructors are strict: they accept only quaternions within
``QUAT_NORM_EXACT`` of unit norm (they still restore sign continuity).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lfdia_drake.common import rotations
from lfdia_drake.demonstration.checks import (
    QUAT_NORM_EXACT,
    QUAT_NORM_WARN,
    check_finite,
    check_gripper,
    check_quaternion_norms,
    check_times,
)
from lfdia_drake.common.errors import DemonstrationError

DEVICE = "device"
POSE_FIELDS = ("x", "y", "z", "qw", "qx", "qy", "qz")


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class BodyTrajectory:
    """Pose trajectory of one tracked body.

    Attributes
    ----------
    positions : ndarray, shape (n, 3)
        Origin of the body frame in the world frame, m.
    quaternions : ndarray, shape (n, 4)
        Orientation (w, x, y, z), unit norm, sign-continuous (made so on
        construction).
    visible : ndarray of bool, shape (n,), or None
        False where the tracker lost the body (its pose is then held or
        interpolated by the recorder); None if the tracker reported nothing.
    name : str
        Body name, used in error messages only.
    """

    positions: np.ndarray
    quaternions: np.ndarray
    visible: np.ndarray | None = None
    name: str = field(default="body", compare=False)

    def __post_init__(self):
        p = np.array(self.positions, dtype=float)
        q = np.array(self.quaternions, dtype=float)
        if p.ndim != 2 or p.shape[1] != 3:
            raise DemonstrationError(f"body '{self.name}': positions must have shape (n, 3); got {p.shape}")
        if q.shape != (len(p), 4):
            raise DemonstrationError(
                f"body '{self.name}': quaternions must have shape ({len(p)}, 4); got {q.shape}"
            )
        check_finite(p, [f"{self.name}.{c}" for c in "xyz"])
        check_finite(q, [f"{self.name}.q{c}" for c in "wxyz"])
        q = check_quaternion_norms(q, body=self.name)
        object.__setattr__(self, "positions", _frozen(p))
        object.__setattr__(self, "quaternions", _frozen(rotations.make_continuous(q)))
        if self.visible is not None:
            v = np.asarray(self.visible)
            if v.shape != (len(p),):
                raise DemonstrationError(f"body '{self.name}': visible must have shape ({len(p)},); got {v.shape}")
            if v.dtype != bool:
                bad = np.flatnonzero((v != 0) & (v != 1))
                if len(bad):
                    raise DemonstrationError("visible must be 0 or 1", row=int(bad[0]) + 1,
                                             column=f"{self.name}.visible")
                v = v.astype(bool)
            object.__setattr__(self, "visible", _frozen(v.copy()))

    @property
    def n_samples(self) -> int:
        return len(self.positions)

    def take(self, index) -> "BodyTrajectory":
        """Sub-trajectory at the given sample indices or slice."""
        vis = None if self.visible is None else self.visible[index]
        return BodyTrajectory(self.positions[index], self.quaternions[index], vis, name=self.name)


@dataclass(frozen=True, eq=False)
class Demonstration:
    """One demonstration: sample times, tracked bodies and gripper signal.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times, s, strictly increasing.
    bodies : dict of str to BodyTrajectory
        Tracked bodies, each with n samples; must contain ``"device"``.
    gripper : ndarray, shape (n,), or None
        Gripper command in [0, 1], 1 = closed; None if not recorded.
    source : str or None
        Where the data came from (file path, generator), for messages.
    """

    t: np.ndarray
    bodies: dict
    gripper: np.ndarray | None = None
    source: str | None = None

    def __post_init__(self):
        t = np.array(self.t, dtype=float)
        if t.ndim != 1 or len(t) < 1:
            raise DemonstrationError(f"t must have shape (n,) with n >= 1; got {t.shape}", path=self.source)
        check_finite(t[:, None], ["t"], path=self.source)
        check_times(t, path=self.source)
        if not isinstance(self.bodies, dict) or DEVICE not in self.bodies:
            raise DemonstrationError("bodies must be a dict containing 'device'", path=self.source)
        bodies = {}
        for name, body in self.bodies.items():
            if not isinstance(body, BodyTrajectory):
                raise DemonstrationError(f"body '{name}' must be a BodyTrajectory", path=self.source)
            if body.n_samples != len(t):
                raise DemonstrationError(
                    f"body '{name}' has {body.n_samples} samples, t has {len(t)}", path=self.source
                )
            bodies[name] = body if body.name == name else BodyTrajectory(
                body.positions, body.quaternions, body.visible, name=name)
        object.__setattr__(self, "t", _frozen(t))
        object.__setattr__(self, "bodies", bodies)
        if self.gripper is not None:
            object.__setattr__(self, "gripper", _frozen(check_gripper(self.gripper, len(t), path=self.source)))

    # -- construction -------------------------------------------------------
    @classmethod
    def from_arrays(cls, t, device_positions, device_quaternions, *, bodies=None, gripper=None,
                    device_visible=None, source=None) -> "Demonstration":
        """Build a demonstration from plain arrays, normalising quaternions.

        Parameters
        ----------
        t : array_like, shape (n,)
            Sample times, s, strictly increasing.
        device_positions : array_like, shape (n, 3)
            Device TCP positions, m.
        device_quaternions : array_like, shape (n, 4)
            Device orientations (w, x, y, z); norms within ``QUAT_NORM_WARN``
            of 1 are normalised with a warning, signs made continuous.
        bodies : dict, optional
            Further bodies: name -> ``(positions, quaternions)``,
            ``(positions, quaternions, visible)`` or a BodyTrajectory.
        gripper : array_like, shape (n,), optional
            Gripper command in [0, 1].
        device_visible : array_like of bool, shape (n,), optional
        source : str, optional
        """
        spec = {DEVICE: (device_positions, device_quaternions, device_visible)}
        for name, value in (bodies or {}).items():
            if name == DEVICE:
                raise DemonstrationError("pass the device through device_positions/device_quaternions, not bodies")
            spec[name] = value
        built = {}
        for name, value in spec.items():
            if isinstance(value, BodyTrajectory):
                value = (value.positions, value.quaternions, value.visible)
            if not isinstance(value, (tuple, list)) or len(value) not in (2, 3):
                raise DemonstrationError(f"body '{name}': expected (positions, quaternions[, visible])")
            p, q, *vis = value
            q = np.asarray(q, dtype=float)
            if q.ndim == 2 and q.shape[1] == 4 and np.all(np.isfinite(q)):
                q = check_quaternion_norms(q, body=name, path=source, lenient=True)
            built[name] = BodyTrajectory(p, q, vis[0] if vis else None, name=name)
        return cls(t, built, gripper, source)

    # -- queries --------------------------------------------------------------
    @property
    def n_samples(self) -> int:
        return len(self.t)

    @property
    def duration(self) -> float:
        """``t[-1] - t[0]``, s."""
        return float(self.t[-1] - self.t[0])

    @property
    def sample_rate(self) -> float:
        """Median sample rate, Hz (needs at least two samples)."""
        if self.n_samples < 2:
            raise DemonstrationError("sample rate needs at least two samples", path=self.source)
        return float(1.0 / np.median(np.diff(self.t)))

    @property
    def body_names(self) -> tuple:
        return tuple(self.bodies)

    @property
    def device(self) -> BodyTrajectory:
        return self.bodies[DEVICE]

    def body(self, name: str) -> BodyTrajectory:
        """The trajectory of body ``name``; DemonstrationError if not tracked."""
        try:
            return self.bodies[name]
        except KeyError:
            raise DemonstrationError(
                f"no body '{name}' in the demonstration (bodies: {', '.join(self.bodies)})", path=self.source
            ) from None

    # -- derived demonstrations ---------------------------------------------
    def take(self, index) -> "Demonstration":
        """Demonstration restricted to the given sample indices or slice."""
        bodies = {n: b.take(index) for n, b in self.bodies.items()}
        grip = None if self.gripper is None else self.gripper[index]
        return Demonstration(self.t[index], bodies, grip, self.source)

    def slice_time(self, t0: float, t1: float) -> "Demonstration":
        """Samples with ``t0 <= t <= t1`` (s); raises if there are none."""
        keep = np.flatnonzero((self.t >= t0) & (self.t <= t1))
        if len(keep) == 0:
            raise DemonstrationError(
                f"no samples in [{t0:g}, {t1:g}] s (demonstration spans "
                f"[{self.t[0]:g}, {self.t[-1]:g}] s)", path=self.source)
        return self.take(slice(keep[0], keep[-1] + 1))

    def with_time_offset(self, offset: float) -> "Demonstration":
        """Same samples with ``offset`` (s) added to every time."""
        return Demonstration(self.t + float(offset), self.bodies, self.gripper, self.source)

    def validate(self, *, min_samples: int = 2, required_bodies=(DEVICE,)) -> "Demonstration":
        """Check sample count and required bodies; return self or raise."""
        if self.n_samples < min_samples:
            raise DemonstrationError(
                f"{self.n_samples} samples, at least {min_samples} needed", path=self.source)
        missing = [b for b in required_bodies if b not in self.bodies]
        if missing:
            raise DemonstrationError(f"missing required bodies: {', '.join(missing)}", path=self.source)
        return self

    def issues(self) -> list:
        """Non-fatal observations about the data (gaps, lost tracking, ...)."""
        out = []
        if self.n_samples >= 2:
            dt = np.diff(self.t)
            med = np.median(dt)
            gaps = np.flatnonzero(dt > 1.5 * med)
            if len(gaps):
                out.append(f"{len(gaps)} gap(s) longer than 1.5 sample periods (largest {dt.max():.3g} s "
                           f"after t = {self.t[gaps[np.argmax(dt[gaps])]]:.3f} s)")
        for name, body in self.bodies.items():
            if body.visible is not None and not np.all(body.visible):
                out.append(f"body '{name}' not visible in {int((~body.visible).sum())} sample(s)")
        return out


