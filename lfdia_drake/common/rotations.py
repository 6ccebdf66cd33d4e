"""Unit quaternions (w, x, y, z) and rotation vectors: the one conversion module.

All functions broadcast over leading dimensions: a quaternion array has shape
(..., 4) ordered (w, x, y, z), a rotation vector (..., 3) in radians. The
quaternion logarithm here is the *half-angle* log, ``log(q) = u * theta/2``
for ``q = (cos(theta/2), u sin(theta/2))``, so ``2 * log(q)`` is the rotation
vector ``u * theta`` used by the CDMP error (thesis eq. 3.7).

Conversions to Drake types (``Quaternion``, ``RotationMatrix``) are the only
place where Drake's own quaternion order enters; Drake also uses (w, x, y, z).

Own code is kept where the CDMP needs it: the half-angle log/exp and the
orientation error (eq. 3.7), the left Jacobian of the rotational
coupling gradients, and small-array products on the control path, where a
SciPy ``Rotation`` object costs more than it saves. Conversions with no
such need (rotation matrix to quaternion) use SciPy's vectorised code.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from lfdia_drake.common.errors import InputError

_SMALL = 1e-12  # below this norm a rotation vector counts as zero


def as_quaternions(q, *, name: str = "q") -> np.ndarray:
    """Return ``q`` as a float array of shape (..., 4), or raise InputError."""
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (4,):
        raise InputError(f"{name} must have shape (..., 4) as (w, x, y, z); got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise InputError(f"{name} contains NaN or inf")
    return q


def normalize(q) -> np.ndarray:
    """Unit quaternion(s) of the same direction; raises on zero norm."""
    q = as_quaternions(q)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n < _SMALL):
        raise InputError("quaternion of zero norm cannot be normalised")
    return q / n



#: ``|norm - 1|`` up to which a quaternion is a unit quaternion as it stands
#: (covers 9-significant-digit files and chains of products).
UNIT_NORM_TOL = 1e-6
#: ``|norm - 1|`` up to which a quaternion is taken as a rotation and
#: normalised (tracker output, hand-typed values); beyond, it is refused.
NORMALIZE_NORM_TOL = 1e-2


def check_unit(q, *, name: str, tolerance: float = NORMALIZE_NORM_TOL) -> np.ndarray:
    """``q / |q|`` for one (4,) or many (n, 4) quaternions (w, x, y, z).

    InputError naming ``name`` (and the first bad sample) if a value is not
    finite or ``|norm - 1| > tolerance``. The one place that decides what
    counts as a unit quaternion; see :data:`UNIT_NORM_TOL` and
    :data:`NORMALIZE_NORM_TOL`.
    """
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (4,) or q.ndim > 2 or not np.all(np.isfinite(q)):
        raise InputError(f"{name} must be a finite quaternion (w, x, y, z) or an (n, 4) array; got shape {q.shape}")
    n = np.linalg.norm(q, axis=-1)
    bad = np.abs(n - 1.0) > tolerance
    if np.any(bad):
        if q.ndim == 1:
            raise InputError(f"{name} must be a unit quaternion (w, x, y, z); got norm {float(n):.6g}")
        i = int(np.argmax(np.abs(n - 1.0)))
        raise InputError(f"{name} must be unit quaternions; sample {i} has norm {n[i]:.6g}")
    return q / n[..., None]


def conjugate(q) -> np.ndarray:
    """Conjugate (= inverse for unit quaternions), shape (..., 4)."""
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def multiply(p, q) -> np.ndarray:
    """Hamilton product ``p * q``; rotation q is applied first, then p."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    if p.ndim == 1 and q.ndim == 1:  # single quaternions: skip the broadcasting machinery
        return np.array(multiply_floats(p.tolist(), q.tolist()))
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def multiply_floats(p, q) -> tuple:
    """:func:`multiply` of two quaternions given as 4 floats each (w, x, y, z): a tuple of 4
    floats, for a control step's arithmetic without arrays."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return (pw * qw - px * qx - py * qy - pz * qz, pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx, pw * qz + px * qy - py * qx + pz * qw)


def unit_floats(q) -> tuple:
    """``q / |q|`` for a quaternion given as 4 floats (no zero-norm check: a state's quaternion)."""
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    return w / n, x / n, y / n, z / n


def log(q) -> np.ndarray:
    """Half-angle quaternion logarithm, (..., 4) -> (..., 3).

    For ``q = (cos a, u sin a)`` returns ``u a``, with ``a`` in [0, pi]. The
    sign of ``q`` matters (``log(-q)`` has angle ``pi - a``); callers that want
    the shortest rotation pass ``q`` with ``w >= 0`` (see :func:`shortest`).
    """
    q = np.asarray(q, dtype=float)
    if q.ndim == 1:
        w, x, y, z = q.tolist()
        nv = math.sqrt(x * x + y * y + z * z)
        scale = math.atan2(nv, w) / nv if nv > _SMALL else (1.0 / w if w != 0 else 1.0)
        return np.array([x * scale, y * scale, z * scale])
    w = q[..., 0]
    v = q[..., 1:]
    nv = np.linalg.norm(v, axis=-1)
    angle = np.arctan2(nv, w)
    # angle / sin(angle) written with nv so it stays exact near zero
    scale = np.where(nv > _SMALL, angle / np.where(nv > _SMALL, nv, 1.0), 1.0 / np.where(np.abs(w) > 0, w, 1.0))
    return v * scale[..., None]


def exp(r) -> np.ndarray:
    """Quaternion exponential of a pure (half-angle) vector, (..., 3) -> (..., 4)."""
    r = np.asarray(r, dtype=float)
    if r.ndim == 1:
        return np.array(exp_floats(*r.tolist()))
    a = np.linalg.norm(r, axis=-1)
    sinc = np.where(a > _SMALL, np.sin(a) / np.where(a > _SMALL, a, 1.0), 1.0 - a * a / 6.0)
    return np.concatenate([np.cos(a)[..., None], r * sinc[..., None]], axis=-1)


def exp_floats(x: float, y: float, z: float) -> tuple:
    """:func:`exp` of one pure vector given as 3 floats: a tuple of 4 floats (w, x, y, z)."""
    a = math.sqrt(x * x + y * y + z * z)
    sinc = math.sin(a) / a if a > _SMALL else 1.0 - a * a / 6.0
    return math.cos(a), x * sinc, y * sinc, z * sinc


def shortest(q) -> np.ndarray:
    """Same rotation with ``w >= 0`` (the shorter of the two arcs)."""
    q = np.asarray(q, dtype=float)
    if q.ndim == 1:
        return -q if q[0] < 0.0 else q
    return np.where(q[..., :1] < 0.0, -q, q)


def quaternion_to_rotation_vector(q) -> np.ndarray:
    """Rotation vector (axis * angle, rad) of the shortest rotation equal to q."""
    return 2.0 * log(shortest(q))


def rotation_vector_to_quaternion(r) -> np.ndarray:
    """Unit quaternion of rotation vector ``r`` (axis * angle, rad)."""
    return exp(0.5 * np.asarray(r, dtype=float))


def orientation_error(q_goal, q) -> np.ndarray:
    """CDMP orientation error ``e_q = 2 log(q_goal * conj(q))`` (eq. 3.7), rad.

    The rotation vector, in the world frame, that turns ``q`` into
    ``q_goal``. It is taken on the shorter arc, so |e_q| <= pi.
    """
    q_goal = np.asarray(q_goal, dtype=float)
    q = np.asarray(q, dtype=float)
    if q_goal.ndim == 1 and q.ndim == 1:  # one pair (every control step): the same product in floats
        return np.array(orientation_error_floats(q_goal.tolist(), q.tolist()))
    return 2.0 * log(shortest(multiply(q_goal, conjugate(q))))


def orientation_error_floats(q_goal, q) -> tuple:
    """:func:`orientation_error` of one pair of quaternions given as 4 floats each: a tuple of 3 floats."""
    pw, px, py, pz = q_goal
    qw, qx, qy, qz = q
    w = pw * qw + px * qx + py * qy + pz * qz
    x = -pw * qx + px * qw - py * qz + pz * qy
    y = -pw * qy + px * qz + py * qw - pz * qx
    z = -pw * qz - px * qy + py * qx + pz * qw
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    nv = math.sqrt(x * x + y * y + z * z)
    scale = 2.0 * (math.atan2(nv, w) / nv if nv > _SMALL else (1.0 / w if w != 0 else 1.0))
    return x * scale, y * scale, z * scale


def make_continuous(q) -> np.ndarray:
    """Flip signs along axis 0 so consecutive quaternions have dot >= 0.

    q and -q are the same rotation; trackers may switch between them. The
    first sample keeps its sign. Input shape (n, 4).
    """
    q = np.array(q, dtype=float, copy=True)
    if q.ndim != 2 or q.shape[1] != 4:
        raise InputError(f"quaternion series must have shape (n, 4); got {q.shape}")
    if len(q) < 2:
        return q
    dots = np.einsum("ij,ij->i", q[1:], q[:-1])
    # cumulative parity of flips: sample i flips when an odd number of
    # negative dots precede it
    flips = np.concatenate([[False], np.cumsum(dots < 0.0) % 2 == 1])
    q[flips] *= -1.0
    return q


def left_jacobian(r) -> np.ndarray:
    """Left Jacobian of SO(3)'s exponential at rotation vector ``r``, (...,3,3).

    If ``R(t) = Exp(r(t))`` then the world-frame angular velocity is
    ``omega = J_l(r) @ dr/dt``.
    """
    r = np.asarray(r, dtype=float)
    if r.ndim == 1:
        return _left_jacobian_single(r)
    a = np.linalg.norm(r, axis=-1)
    K = skew(r)
    small = a < 1e-6
    a_safe = np.where(small, 1.0, a)
    c1 = np.where(small, 0.5 - a * a / 24.0, (1.0 - np.cos(a)) / a_safe**2)
    c2 = np.where(small, 1.0 / 6.0 - a * a / 120.0, (a - np.sin(a)) / a_safe**3)
    eye = np.broadcast_to(np.eye(3), K.shape)
    return eye + c1[..., None, None] * K + c2[..., None, None] * (K @ K)


def left_jacobian_coefficients(a2: float) -> tuple:
    """``(c1, c2)`` of ``J_l(r) = I + c1 [r]x + c2 [r]x^2`` for one rotation of squared angle ``a2`` (rad^2):
    ``(1 - cos a) / a^2`` and ``(a - sin a) / a^3``, by their series below 1e-6 rad."""
    a = math.sqrt(a2)
    if a < 1e-6:
        return 0.5 - a2 / 24.0, 1.0 / 6.0 - a2 / 120.0
    return (1.0 - math.cos(a)) / a2, (a - math.sin(a)) / (a2 * a)


def _left_jacobian_single(r) -> np.ndarray:
    x, y, z = r.tolist()
    c1, c2 = left_jacobian_coefficients(x * x + y * y + z * z)
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + c1 * K + c2 * (K @ K)


def skew(v) -> np.ndarray:
    """Cross-product matrix ``[v]x`` of shape (..., 3, 3)."""
    v = np.asarray(v, dtype=float)
    x, y, z = np.moveaxis(v, -1, 0)
    o = np.zeros_like(x)
    return np.stack(
        [np.stack([o, -z, y], -1), np.stack([z, o, -x], -1), np.stack([-y, x, o], -1)], -2
    )


def to_rotation_matrix(q) -> np.ndarray:
    """Rotation matrix R (…,3,3) of unit quaternion q; ``v_W = R @ v_B``."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def z_axis(q) -> np.ndarray:
    """The z axis of frame B in A, ``R_AB[:, 2]``, of unit quaternion(s) ``q_AB``; (3,) or (..., 3)."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=-1)


def from_rotation_matrix(R) -> np.ndarray:
    """Unit quaternion (w >= 0) of rotation matrix R, shape (..., 3, 3) -> (..., 4).

    SciPy's vectorised conversion (it also projects a slightly
    non-orthogonal R onto the nearest rotation); reordered to (w, x, y, z).
    """
    R = np.asarray(R, dtype=float)
    xyzw = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat()
    return shortest(xyzw[:, [3, 0, 1, 2]]).reshape(R.shape[:-2] + (4,))


def from_axis_angle(axis, angle) -> np.ndarray:
    """Unit quaternion of a rotation by ``angle`` (rad) about unit ``axis``."""
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    angle = np.asarray(angle, dtype=float)
    return rotation_vector_to_quaternion(axis * angle[..., None])


def from_rpy(roll, pitch, yaw) -> np.ndarray:
    """Quaternion of extrinsic x-y-z (roll, pitch, yaw) angles in rad, as Drake's RollPitchYaw."""
    qx = from_axis_angle([1.0, 0.0, 0.0], roll)
    qy = from_axis_angle([0.0, 1.0, 0.0], pitch)
    qz = from_axis_angle([0.0, 0.0, 1.0], yaw)
    return multiply(qz, multiply(qy, qx))


def angle_between(p, q) -> np.ndarray:
    """Rotation angle (rad, in [0, pi]) between orientations p and q."""
    # atan2 of the relative rotation keeps full precision near zero, where
    # arccos of the dot product loses half the digits.
    rel = multiply(np.asarray(p, float), conjugate(q))
    return 2.0 * np.arctan2(np.linalg.norm(rel[..., 1:], axis=-1), np.abs(rel[..., 0]))


def to_drake_quaternion(q):
    """pydrake ``Quaternion`` of a unit quaternion (w, x, y, z)."""
    from pydrake.common.eigen_geometry import Quaternion

    return Quaternion(normalize(q))


def from_drake_quaternion(quaternion) -> np.ndarray:
    """(w, x, y, z) array of a pydrake ``Quaternion``."""
    return np.asarray(quaternion.wxyz(), dtype=float)


def to_rigid_transform(p, q):
    """pydrake ``RigidTransform`` X from position p (m) and quaternion q."""
    from pydrake.math import RigidTransform, RotationMatrix

    return RigidTransform(RotationMatrix(to_drake_quaternion(q)), np.asarray(p, float))


def from_rigid_transform(X):
    """(p (3,), q (4,)) of a pydrake ``RigidTransform``; q has w >= 0."""
    q = from_drake_quaternion(X.rotation().ToQuaternion())
    return np.asarray(X.translation(), float).copy(), shortest(q)


def pose_matrix(p, q) -> np.ndarray:
    """Homogeneous matrices (..., 4, 4) of poses ``(p (..., 3) m, q (..., 4))``; q need not be unit.

    The batch form of HAP's IK (per pose a RigidTransform would cost more
    than the closed-form IK saves; docs/architecture.md, "Poses across
    boundaries").
    """
    p = np.asarray(p, dtype=float)
    q = normalize(q)
    X = np.zeros(np.broadcast_shapes(p.shape[:-1], q.shape[:-1]) + (4, 4))
    X[..., :3, :3] = to_rotation_matrix(q)
    X[..., :3, 3] = p
    X[..., 3, 3] = 1.0
    return X


def pose_from_matrix(X) -> tuple:
    """``(p (..., 3), q (..., 4))`` (w >= 0) of homogeneous matrices (..., 4, 4)."""
    X = np.asarray(X, dtype=float)
    return X[..., :3, 3].copy(), from_rotation_matrix(X[..., :3, :3])


def slerp(q0, q1, u) -> np.ndarray:
    """Shorter-arc interpolation from ``q0`` (u = 0) to ``q1`` (u = 1).

    ``q0``, ``q1`` (..., 4) broadcast against ``u`` (...,); returns unit
    quaternions (..., 4). Vectorised: rows of ``q0``/``q1`` pair with rows
    of ``u``, or one pair is swept over many ``u``.
    """
    q0, q1 = normalize(q0), normalize(q1)
    rel = shortest(multiply(conjugate(q0), q1))
    return normalize(multiply(q0, exp(np.asarray(u, float)[..., None] * log(rel))))


def compose_poses(X_AB, X_BC) -> tuple:
    """``X_AC = X_AB X_BC`` of poses given as ``(p (3,) m, q (4,) (w, x, y, z))``."""
    return X_AB[0] + to_rotation_matrix(X_AB[1]) @ X_BC[0], normalize(multiply(X_AB[1], X_BC[1]))


def invert_pose(X_AB) -> tuple:
    """``X_BA`` of a pose ``(p, q)``."""
    q = conjugate(X_AB[1])
    return -(to_rotation_matrix(q) @ X_AB[0]), q

