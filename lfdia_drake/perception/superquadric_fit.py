"""One superquadric fitted to the points of one object, robust to noise, outliers and partial views.

The residual of a point is by default its first-order *surface distance*
``(rho - 1) / |grad rho|`` (m), with ``rho`` the gauge of
:mod:`lfdia_drake.fields.superquadric` (``rho = F^(eps1/2)``, erratum 1).
The *radial distance* along the ray from the shape's centre,
``|p_S| (1 - 1/rho)``, the one the thesis' fields use, is kept
(``residual="radial"``): it exceeds the surface distance by ``1 / cos`` of
the angle between that ray and the normal, so on a thin wall's long face
it multiplies the noise of a point by up to 10 and a deeper shape (smaller
angles) lowers its cost: one camera's view of a wall came out 3.6 mm too
thick with it. Solina and Bajcsy (1990) minimise ``sqrt(abc) (F^eps1 - 1)``
(unitless, ``residual="solina"``), kept to be measured against.

Outliers are handled the way the EMS method of Liu et al. (CVPR 2022)
models them: each point is an inlier with a Gaussian error of variance
sigma^2 or an outlier uniform over the cloud's bounding box; an
expectation step gives every point its inlier probability and the next
least-squares step weighs its residual by it (``outliers="ems"``).

A partial view (one camera sees two or three faces of a box) leaves the
far side unobserved. Three priors from what the sensor knows bound it:
the *free space* the cameras saw through (every ray's point deepest in the
shape held outside it: occlusion-aware fitting, as the visibility terms of
Bohg et al., 2011, and Vezzani et al., 2017), the *support plane* (an
object standing on the bench has its lowest point on it and its z axis
along its normal), and, among the shapes those allow, the *smallest*
(a last least-squares term on the sum of the half sizes, scaled so that it
moves a seen face by about ``3 sigma^2 / size``, 0.06 mm for a 5 cm box
with 1 mm noise; an unseen face it moves to the last seen point).
Starting values come from the cloud's principal axes (each of the three as
the shape's z) or, on a support plane, from the footprint's axes; the
lowest robust cost, measured against the free space at each result, is kept.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
from scipy.optimize import least_squares
from scipy.special import beta as beta_function
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from lfdia_drake.common.errors import PointCloudError
from lfdia_drake.common.rotations import from_rotation_matrix, left_jacobian
from lfdia_drake.fields.superquadric import GaugeParams, gauge

# convex shapes, away from the sharp limits where the gauge is stiff; 0.02 so that a box's rounded edges
# (about 5 % of its half size wide at eps 0.05) do not pull a partial view's unseen face outwards
EPS_BOUNDS = (0.02, 1.9)
SIZE_BOUNDS_M = (1e-3, 5.0)
MIN_POINTS = 30


@dataclasses.dataclass(frozen=True)
class SuperquadricFit:
    """A fitted shape: half sizes ``radii`` (3,) m, ``eps`` (eps1, eps2), pose ``p_WS`` m, ``q_WS`` (w, x, y, z).

    ``rms_radial_m``: RMS radial residual of the inliers, ``rms_distance_m``
    their RMS first-order distance to the surface; ``inlier_fraction``
    the points counted as inliers (weight > 0.5); ``n_points`` used;
    ``seconds`` the fit's CPU time.
    """

    radii: np.ndarray
    eps: np.ndarray
    p_WS: np.ndarray
    q_WS: np.ndarray
    rms_radial_m: float
    rms_distance_m: float
    inlier_fraction: float
    n_points: int
    seconds: float
    weights: np.ndarray = dataclasses.field(repr=False, default=None)

    @property
    def volume_m3(self) -> float:
        return superquadric_volume(self.radii, self.eps)

    def radial_residuals(self, p_W) -> np.ndarray:
        """Radial distance (m, + outside) of world points (n, 3) to the fitted surface."""
        R = Rotation.from_quat(np.roll(self.q_WS, -1)).as_matrix()
        return _radial(((np.asarray(p_W, float) - self.p_WS) @ R), GaugeParams(self.radii, self.eps))


def one_blas_thread():
    """Context in which OpenBLAS (NumPy's, SciPy's) runs on one thread.

    A fit's linear algebra is many small SVDs and products (n x 11): spread
    over threads on a 2-core machine shared with other work they wait on one
    another, and the fits ran 3 to 4x slower in CPU time than on one thread
    (measured, OMP_NUM_THREADS unset against 1). ``threadpoolctl`` sets it at
    run time, after NumPy has loaded, and restores it on exit.
    """
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


def superquadric_volume(radii, eps) -> float:
    """Volume (m^3) of a superquadric: ``2 a b c e1 e2 B(e1/2 + 1, e1) B(e2/2, e2/2)`` (Jaklic et al., 2000)."""
    a, b, c = np.asarray(radii, float)
    e1, e2 = np.asarray(eps, float)
    return float(2.0 * a * b * c * e1 * e2 * beta_function(e1 / 2 + 1, e1) * beta_function(e2 / 2, e2 / 2))


def _radial(p_S: np.ndarray, params: GaugeParams) -> np.ndarray:
    rho = gauge(p_S, params)
    return np.linalg.norm(p_S, axis=1) * (1.0 - 1.0 / np.maximum(rho, 1e-12))


def _surface_distance(p_S: np.ndarray, params: GaugeParams) -> np.ndarray:
    """First-order Euclidean distance (m, + outside) to the surface, ``(rho - 1) / |grad rho|``.

    The radial distance along the ray from the centre exceeds the distance
    to the surface by ``1 / cos`` of the angle between ray and normal (about
    8x on the long face of a 60 x 6 cm wall); this one does not, to first order.
    """
    rho, grad = gauge(p_S, params, with_gradient=True)
    return (rho - 1.0) / np.maximum(np.linalg.norm(grad, axis=1), 1e-12)


def _solina(p_S: np.ndarray, params: GaugeParams, radii: np.ndarray) -> np.ndarray:
    rho = gauge(p_S, params)
    # F^eps1 = rho^2; the sqrt(abc) factor prefers the smallest shape that fits (Solina and Bajcsy)
    return np.sqrt(np.prod(radii)) * (rho**2 - 1.0)


def _exp_so3(r) -> np.ndarray:
    """Rotation matrix (3, 3) of the rotation vector ``r`` (rad), Rodrigues' formula in floats: it runs at
    every residual evaluation, where NumPy's per-call overhead on 3-vectors was a fifth of a fit."""
    x, y, z = float(r[0]), float(r[1]), float(r[2])
    a2 = x * x + y * y + z * z
    if a2 < 1e-12:
        s, c = 1.0 - a2 / 6.0, 0.5 - a2 / 24.0  # sin(a)/a, (1 - cos a)/a^2
    else:
        a = math.sqrt(a2)
        s, c = math.sin(a) / a, (1.0 - math.cos(a)) / a2
    return np.array([[1.0 - c * (y * y + z * z), c * x * y - s * z, c * x * z + s * y],
                     [c * x * y + s * z, 1.0 - c * (x * x + z * z), c * y * z - s * x],
                     [c * x * z - s * y, c * y * z + s * x, 1.0 - c * (x * x + y * y)]])


def _unpack(x):
    return np.exp(x[:3]), x[3:5], x[5:8], _exp_so3(x[8:11])


def _params(radii, eps) -> GaugeParams:
    """GaugeParams of one shape without the input checks (the solver's bounds keep radii and exponents valid)."""
    out = GaugeParams.__new__(GaugeParams)
    e1, e2 = float(eps[0]), float(eps[1])
    out.inv_radii = (1.0 / np.asarray(radii, float))[None]
    out.p1, out.p2, out.r21, out.h1 = np.array([2.0 / e1]), np.array([2.0 / e2]), np.array([e2 / e1]), np.array([e1 / 2])
    out.E = np.array([[2.0 / e2, 2.0 / e2, 2.0 / e1]])
    out.Em = out.E - 1.0
    return out


def _residuals(x, points, weights, kind):
    radii, eps, p, R = _unpack(x)
    p_S = (points - p) @ R
    params = _params(radii, eps)
    if kind == "distance":
        r = _surface_distance(p_S, params)
    else:
        r = _radial(p_S, params) if kind == "radial" else _solina(p_S, params, radii)
    return np.sqrt(weights) * r


def _distance_jacobian(x, points, weights):
    """Gauss-Newton Jacobian (n, 11) of the first-order distance ``(rho - 1) / |grad rho|``.

    The scale ``1 / |grad rho|`` is held fixed (its derivative is multiplied
    by ``rho - 1``, which vanishes on the surface where the fit converges):
    ``d r / d x = (d rho / d x) / |grad rho|``, with ``d rho / d p_S = grad``,
    ``d rho / d log a_j = -grad_j p_S_j`` (degree-1 homogeneity) and the pose
    through ``p_S = R^T (p_W - p)`` as in :func:`_radial_jacobian`.
    """
    radii, eps, p, R = _unpack(x)
    p_S = (points - p) @ R
    params = _params(radii, eps)
    rho, grad = gauge(p_S, params, with_gradient=True)
    scale = 1.0 / np.maximum(np.linalg.norm(grad, axis=1), 1e-12)
    J = np.empty((len(points), 11))
    J[:, 0:3] = -grad * p_S
    for j in range(2):
        h = 1e-6
        e = eps.copy()
        e[j] += h
        J[:, 3 + j] = (gauge(p_S, _params(radii, e)) - rho) / h
    J[:, 5:8] = -grad @ R.T
    J[:, 8:11] = np.cross(grad, p_S) @ left_jacobian(x[8:11]).T
    return (np.sqrt(weights) * scale)[:, None] * J


def _radial_jacobian(x, points, weights, kind):
    """d(residual)/dx (n, 11) of the radial residual: closed form but for the two exponents.

    With ``p_S = R^T (p_W - p)``, ``R = Exp(r)``: ``d p_S / d r = [p_S]x J_r(r)``
    (right Jacobian ``J_r(r) = J_l(r)^T``); the gauge is homogeneous in
    ``p_S / radii``, so ``d rho / d log a_j = -(d rho / d p_S)_j p_S_j``.
    """
    radii, eps, p, R = _unpack(x)
    p_S = (points - p) @ R
    params = _params(radii, eps)
    rho, grad = gauge(p_S, params, with_gradient=True)
    rho = np.maximum(rho, 1e-12)
    n = np.maximum(np.linalg.norm(p_S, axis=1), 1e-12)
    d = n * (1.0 - 1.0 / rho)
    k = n / rho**2
    dd_dpS = p_S * ((1.0 - 1.0 / rho) / n)[:, None] + k[:, None] * grad
    J = np.empty((len(points), 11))
    J[:, 0:3] = -k[:, None] * grad * p_S
    for j in range(2):
        h = 1e-6
        e = eps.copy()
        e[j] += h
        J[:, 3 + j] = (n * (1.0 - 1.0 / np.maximum(gauge(p_S, _params(radii, e)), 1e-12)) - d) / h
    J[:, 5:8] = -dd_dpS @ R.T
    J[:, 8:11] = np.cross(dd_dpS, p_S) @ left_jacobian(x[8:11]).T
    return np.sqrt(weights)[:, None] * J


def _jacobian(kind):
    return _radial_jacobian if kind == "radial" else "2-point"


@dataclasses.dataclass
class _Terms:
    """What one least-squares solve fits: the object's points (with EMS weights) and the priors.

    ``free`` (k, 3) m: the free-space samples active in this solve, each a
    hinge on its radial residual (0 outside the shape, the depth inside);
    ``plane`` (normal (3,), offset m) and ``plane_weight``: the shape's
    lowest point along the normal is held on the support plane.
    """

    points: np.ndarray
    weights: np.ndarray
    kind: str
    free: np.ndarray = None
    free_weight: float = 1.0
    plane: tuple = None
    plane_weight: float = 0.0
    shrink: float = 0.0
    exact: bool = False


def _half_width(radii, eps, u_S) -> float:
    """Support function (m) of a centred superquadric along the unit direction ``u_S`` of its frame.

    The shape is the unit ball of the nested norm ``|| (||(x/a, y/b)||_p2, z/c) ||_p1``,
    ``p = 2/eps``; its support function is the dual nested norm of ``w = radii * u_S``
    with the dual exponents ``q = p / (p - 1) = 2 / (2 - eps)``.
    """
    q1, q2 = 2.0 / (2.0 - eps[0]), 2.0 / (2.0 - eps[1])
    w = np.abs(radii * u_S) + 1e-300
    xy = (w[0] ** q2 + w[1] ** q2) ** (1.0 / q2)
    return float((xy**q1 + w[2] ** q1) ** (1.0 / q1))


def _bottom_gap(x, plane) -> float:
    """Height (m) of the shape's lowest point above the plane ``n . p = d``: ``n . p - h_S(n) - d``."""
    radii, eps, p, R = _unpack(x)
    n, d = plane
    return float(n @ p - _half_width(radii, np.clip(eps, *EPS_BOUNDS), R.T @ n) - d)


def _resting(x, plane) -> np.ndarray:
    """Residuals (4,) m of an object standing on the plane: its lowest point's height above it, and its z
    axis' tilt from the normal times its height (a box or cylinder on a bench stands on a face)."""
    radii, eps, p, R = _unpack(x)
    n, d = plane
    bottom = n @ p - _half_width(radii, np.clip(eps, *EPS_BOUNDS), R.T @ n) - d
    return np.concatenate([[bottom], (R[:, 2] - n) * radii[2]])


def _resting_floats(x, n, d) -> list:
    """:func:`_resting` on floats (``x`` a list, ``n`` a 3-tuple): its forward differences run 12 times per
    Jacobian, where NumPy's overhead on 3-vectors made them a tenth of a split jig's fit."""
    radii = [math.exp(v) for v in x[:3]]
    e1 = min(max(x[3], EPS_BOUNDS[0]), EPS_BOUNDS[1])
    e2 = min(max(x[4], EPS_BOUNDS[0]), EPS_BOUNDS[1])
    R = _exp_so3(x[8:11]).tolist()
    u = [R[0][k] * n[0] + R[1][k] * n[1] + R[2][k] * n[2] for k in range(3)]  # R^T n
    q1, q2 = 2.0 / (2.0 - e1), 2.0 / (2.0 - e2)
    w = [abs(radii[k] * u[k]) + 1e-300 for k in range(3)]
    xy = (w[0] ** q2 + w[1] ** q2) ** (1.0 / q2)
    support = (xy ** q1 + w[2] ** q1) ** (1.0 / q1)
    bottom = n[0] * x[5] + n[1] * x[6] + n[2] * x[7] - support - d
    return [bottom] + [(R[k][2] - n[k]) * radii[2] for k in range(3)]


def _numeric_jacobian(x, points, weights) -> np.ndarray:
    """Forward differences (n, 11) of the surface distance: its exact Jacobian needs the gauge's Hessian,
    and the Gauss-Newton one (:func:`_distance_jacobian`) is poor at a box's edges, where the trust region
    then stalls short of the minimum.

    One gauge evaluation serves the base point and the nine steps of size and pose: the gauge depends
    on the sizes only through ``p_S / radii``, so a step ``h`` in ``log a_j`` is ``p_S_j exp(-h)`` (and
    its gradient's component j times ``exp(-h)``), and a step in the position or the rotation vector
    moves ``p_S``; the two exponents take one evaluation each.
    """
    radii, eps, p, R = _unpack(x)
    n = len(points)
    d = points - p
    p_S = d @ R
    h = 1e-7 * np.maximum(1.0, np.abs(x))
    stack = np.empty((10, n, 3))
    stack[0] = p_S
    for j in range(3):
        stack[1 + j] = p_S
        stack[1 + j, :, j] *= np.exp(-h[j])
        stack[4 + j] = p_S - h[5 + j] * R[j]  # (points - p - h e_j) @ R
        r = x[8:11].copy()
        r[j] += h[8 + j]
        stack[7 + j] = d @ _exp_so3(r)
    params = _params(radii, eps)
    rho, grad = gauge(stack.reshape(-1, 3), params, with_gradient=True)
    grad = grad.reshape(10, n, 3)
    for j in range(3):  # the chain rule of the scaled coordinate: d/dp_S_j of rho(p_S_j exp(-h))
        grad[1 + j, :, j] *= np.exp(-h[j])
    dist = (rho.reshape(10, n) - 1.0) / np.maximum(np.linalg.norm(grad, axis=2), 1e-12)
    J = np.empty((n, len(x)))
    order = [0, 1, 2, 5, 6, 7, 8, 9, 10]  # stack rows 1..9 -> parameters
    J[:, order] = ((dist[1:] - dist[0]) / h[order, None]).T
    for j in range(2):
        e = eps.copy()
        e[j] += h[3 + j]
        rho_e, grad_e = gauge(p_S, _params(radii, e), with_gradient=True)
        J[:, 3 + j] = ((rho_e - 1.0) / np.maximum(np.linalg.norm(grad_e, axis=1), 1e-12) - dist[0]) / h[3 + j]
    return np.sqrt(weights)[:, None] * J


def _term_residuals(x, t: _Terms):
    out = [_residuals(x, t.points, t.weights, t.kind)]
    if t.free is not None and len(t.free):
        out.append(t.free_weight * np.minimum(_residuals(x, t.free, np.ones(len(t.free)), t.kind), 0.0))
    if t.plane is not None:
        out.append(t.plane_weight * _resting(x, t.plane))
    if t.shrink > 0:
        out.append([np.sqrt(t.shrink * np.sum(np.exp(x[:3])))])
    return np.concatenate(out)


def _term_jacobian(x, t: _Terms):
    if t.kind == "solina":
        from scipy.optimize._numdiff import approx_derivative

        return approx_derivative(_term_residuals, x, args=(t,), bounds=_bounds())
    def jacobian(points, weights):
        if t.kind == "radial":
            return _radial_jacobian(x, points, weights, "radial")
        return _numeric_jacobian(x, points, weights) if t.exact else _distance_jacobian(x, points, weights)

    rows = [jacobian(t.points, t.weights)]
    if t.free is not None and len(t.free):
        ones = np.ones(len(t.free))
        inside = _residuals(x, t.free, ones, t.kind) < 0.0
        rows.append(t.free_weight * inside[:, None] * jacobian(t.free, ones))
    if t.plane is not None:
        n, d = tuple(float(v) for v in t.plane[0]), float(t.plane[1])
        xs = [float(v) for v in x]
        g0, block = _resting_floats(xs, n, d), np.empty((4, len(x)))
        for j in range(len(x)):
            h = 1e-7 * max(1.0, abs(xs[j]))
            y = list(xs)
            y[j] += h
            block[:, j] = [(a - b) / h for a, b in zip(_resting_floats(y, n, d), g0)]
        rows.append(t.plane_weight * block)
    if t.shrink > 0:
        radii, row = np.exp(x[:3]), np.zeros((1, len(x)))
        row[0, :3] = t.shrink * radii / (2.0 * np.sqrt(t.shrink * np.sum(radii)))
        rows.append(row)
    return np.concatenate(rows)


def _active_free(x, free, *, reach_m: float, cap: int, rng) -> np.ndarray | None:
    """Per free ray its point deepest in the shape of ``x``, for the rays that come within ``reach_m`` of it
    (at most ``cap``); fixed points (k, 3) are taken as they are."""
    if free is None or len(free) == 0:
        return None
    if isinstance(free, np.ndarray):
        near = free[_residuals(x, free, np.ones(len(free)), "radial") < reach_m]
    else:
        near = _deepest_free(x, free, reach_m)[1]
    if len(near) > cap:
        near = near[rng.choice(len(near), cap, replace=False)]
    return near if len(near) else None


def _deepest_free(x, free, reach_m: float):
    """(indices (k,), points (k, 3) m in W) of the free rays whose point deepest in the shape of ``x`` has a
    radial distance below ``reach_m`` (m) to it, and those points.

    The golden-section search runs in the shape's frame (no transform per step) and only on the segments
    that meet the shape's box grown by the reach: the shape lies in its box and a point's radial distance
    is at least its distance to it, so the others could not come that near.
    """
    radii, eps, p, R = _unpack(x)
    params = _params(radii, eps)
    rays = free.in_frame(p, R)
    idx = np.flatnonzero(rays.crossing_box(radii + reach_m)) if np.isfinite(reach_m) else np.arange(len(rays))
    if len(idx) == 0:
        return idx, np.zeros((0, 3))
    near_S = rays.take(idx).closest_points(lambda q: gauge(q, params))
    keep = _radial(near_S, params) < reach_m
    return idx[keep], p + near_S[keep] @ R.T


def _starts(points: np.ndarray):
    """Initial parameter vectors: principal axes, each of the three as the shape's z."""
    centre = np.median(points, axis=0)
    _, _, Vt = np.linalg.svd(points - centre, full_matrices=False)
    axes = Vt.T
    if np.linalg.det(axes) < 0:
        axes[:, 2] *= -1
    local = (points - centre) @ axes
    lo, hi = np.percentile(local, [2, 98], axis=0)
    centre = centre + axes @ (0.5 * (lo + hi))
    half = np.maximum(0.5 * (hi - lo), 2 * SIZE_BOUNDS_M[0])
    for k in range(3):
        order = [(k + 1) % 3, (k + 2) % 3, k]  # principal axis k becomes z
        R = axes[:, order]
        if np.linalg.det(R) < 0:
            R[:, 0] *= -1
        yield np.concatenate([np.log(half[order]), [0.5, 0.5], centre, Rotation.from_matrix(R).as_rotvec()])


def _plane_start(points: np.ndarray, plane: tuple, yaw: float = 0.0):
    """Initial parameters of an object standing on the plane: z along its normal, x-y the footprint's axes,
    the height from the plane to the top."""
    n, d = plane
    centre = np.median(points, axis=0)
    x_axis = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    x_axis /= np.linalg.norm(x_axis)
    R = np.column_stack([x_axis, np.cross(n, x_axis), n])
    flat = (points - centre) @ R[:, :2]
    _, _, Vt = np.linalg.svd(flat - flat.mean(axis=0), full_matrices=False)
    c, s = np.cos(yaw), np.sin(yaw)
    R[:, :2] = R[:, :2] @ Vt.T @ np.array([[c, -s], [s, c]])
    if np.linalg.det(R) < 0:
        R[:, 0] *= -1
    local = (points - centre) @ R
    lo, hi = np.percentile(local, [2, 98], axis=0)
    top = float(np.percentile(points @ n - d, 98))
    half = np.maximum(np.array([0.5 * (hi[0] - lo[0]), 0.5 * (hi[1] - lo[1]), 0.5 * top]), 2 * SIZE_BOUNDS_M[0])
    p = centre + R[:, :2] @ (0.5 * (lo[:2] + hi[:2]))
    p = p + n * (0.5 * top - (p @ n - d))
    return np.concatenate([np.log(half), [0.2, 0.5], p, Rotation.from_matrix(R).as_rotvec()])


def _bounds(max_radius_m=SIZE_BOUNDS_M[1]):
    """Bounds of the parameter vector; ``max_radius_m`` one value (m) or one per half size (a, b, c)."""
    top = np.minimum(np.broadcast_to(np.asarray(max_radius_m, float), (3,)), SIZE_BOUNDS_M[1])
    lo = np.concatenate([np.log([SIZE_BOUNDS_M[0]] * 3), [EPS_BOUNDS[0]] * 2, [-np.inf] * 6])
    hi = np.concatenate([np.log(top), [EPS_BOUNDS[1]] * 2, [np.inf] * 6])
    return lo, hi


def surface_area_estimate(radii, eps) -> float:
    """Surface area (m^2) of a superquadric, approximately: Thomsen's ellipsoid formula (p = 1.6075),
    scaled towards the box's 8(ab + bc + ca) (ratio 6/pi) as the exponents go to 0."""
    a, b, c = np.asarray(radii, float)
    p = 1.6075
    ellipsoid = 4 * np.pi * (((a * b) ** p + (a * c) ** p + (b * c) ** p) / 3) ** (1 / p)
    boxiness = 1.0 - min(1.0, float(np.min(eps)))
    return float(ellipsoid * (1.0 + (6.0 / np.pi - 1.0) * boxiness))


def _inlier_weights(r: np.ndarray, sigma: float, area: float, outlier_density: float, w_out: float) -> np.ndarray:
    """EMS-style expectation step: posterior probability that each point is an inlier.

    An inlier lies uniformly on the surface (area ``area``) with a Gaussian
    radial error: density ``N(r; 0, sigma) / area`` (1/m^3), against the
    outliers' uniform ``outlier_density`` (1/m^3) over the cloud's box.
    """
    gauss = np.exp(-0.5 * (r / sigma) ** 2) / (np.sqrt(2 * np.pi) * sigma * area)
    inlier = (1.0 - w_out) * gauss
    return inlier / (inlier + w_out * outlier_density + 1e-300)


def fit_superquadric(p_W, *, residual: str = "distance", outliers: str = "ems", noise_m: float = 0.002,
                     em_iterations: int = 3, max_points: int = 600, seed: int = 0, free_space=None,
                     support_plane=None, free_reach_m: float = 0.01,
                     max_eps2: float | None = None, start=None) -> SuperquadricFit:
    """Fit one superquadric to the points ``p_W`` (n, 3) m of one object.

    Parameters
    ----------
    residual : "distance" (m, the first-order surface distance; default), "radial" (m) or "solina"
        (Solina-Bajcsy's ``sqrt(abc)(F^eps1 - 1)``).
    outliers : "ems" (inlier weights re-estimated ``em_iterations`` times) or
        "none" (plain least squares).
    noise_m : prior radial noise (m): the robust loss's scale and sigma's floor.
    max_points : a larger cloud is subsampled (seeded) to this many points.
    free_space : :class:`lfdia_drake.perception.free_space.FreeRays` or points (k, 3) m, optional
        Space the cameras saw through (:func:`lfdia_drake.perception.free_space.free_rays`):
        the shape must not reach into it. Each solve takes every ray's point
        deepest in the current shape, for the rays within ``free_reach_m``
        of it (an active set, renewed between solves), each as a hinge
        residual on its radial depth (0 outside).
    support_plane : (normal (3,), offset d m), optional
        The object stands on this plane: the shape's lowest point along the
        normal (its support function) is held on it and its z axis along the
        normal (soft residuals as strong as a tenth of the points); the
        starts have their z axis along the normal.
    max_eps2 : upper bound of eps2, optional
        ``fit-scene`` gives 1.0 for a whole object on the bench: a section
        with eps2 near 2 is a diamond, the same square as a box turned
        45 deg (which the 45 deg start gives as a box); one camera's box
        was fitted as that diamond, its axes 45 deg off.
    start : parameter vector (11,), optional
        (log a, log b, log c, eps1, eps2, centre (3,) m, rotation vector (3,)): the one start, in place of
        the principal axes' or the footprint's (a split object's part starts from its prism,
        :meth:`lfdia_drake.perception.stepped_parts.Part.start`).

    Raises
    ------
    PointCloudError
        Fewer than :data:`MIN_POINTS` finite points, or an unknown option.
    """
    with one_blas_thread():
        return _fit_superquadric(p_W, residual=residual, outliers=outliers, noise_m=noise_m,
                                 em_iterations=em_iterations, max_points=max_points, seed=seed,
                                 free_space=free_space, support_plane=support_plane, free_reach_m=free_reach_m,
                                 max_eps2=max_eps2, start=start)


def _fit_superquadric(p_W, *, residual: str, outliers: str, noise_m: float, em_iterations: int, max_points: int,
                      seed: int, free_space, support_plane, free_reach_m: float, max_eps2,
                      start=None) -> SuperquadricFit:
    """:func:`fit_superquadric` on the threads it was called on."""
    if residual not in ("radial", "distance", "solina"):
        raise PointCloudError(f"residual must be 'radial', 'distance' or 'solina'; got {residual!r}")
    if outliers not in ("ems", "none"):
        raise PointCloudError(f"outliers must be 'ems' or 'none'; got {outliers!r}")
    t0 = time.process_time()
    points = np.asarray(p_W, float)
    points = points[np.all(np.isfinite(points), axis=1)] if points.ndim == 2 and points.shape[1:] == (3,) else None
    if points is None or len(points) < MIN_POINTS:
        raise PointCloudError(f"an object needs >= {MIN_POINTS} finite points (n, 3) to be fitted; "
                              f"got {0 if points is None else len(points)}")
    rng = np.random.default_rng(seed)
    if len(points) > max_points:
        points = points[rng.choice(len(points), max_points, replace=False)]
    free = free_space if free_space is None or not isinstance(free_space, (np.ndarray, list)) else (
        np.asarray(free_space, float).reshape(-1, 3))
    plane = None if support_plane is None else (np.asarray(support_plane[0], float), float(support_plane[1]))
    extent = np.ptp(points, axis=0)
    outlier_density = 1.0 / float(np.prod(np.maximum(extent, 1e-3)))
    # no half size beyond the points' largest extent (a partial view shows at least half of every side's
    # length, and the one side it cannot see is bounded by the free space; 1 cm for noise)
    bounds = _bounds(max_radius_m=float(np.max(extent)) + 0.01)
    if max_eps2 is not None:
        bounds[1][4] = max_eps2

    def terms(x, w, shrink=0.0, pts=points, rays=None, exact=False):
        rays = free if rays is None else rays
        active = _active_free(x, rays, reach_m=free_reach_m, cap=len(pts), rng=rng)
        # the plane is known far better than any point: it weighs as much as a tenth of the points together
        return _Terms(pts, w, residual, free=active, plane=plane, plane_weight=float(np.sqrt(0.1 * len(pts))),
                      shrink=shrink, exact=exact)

    def solve(x0, w, nfev, robust=True, shrink=0.0, exact=False, ftol=1e-8, **subset):
        # the Gauss-Newton Jacobian of the surface distance gets near the minimum; the last solves, exact
        t = terms(x0, w, shrink, exact=exact, **subset)
        kw = dict(loss="soft_l1", f_scale=_scale(residual, noise_m, x0)) if robust else {}
        return least_squares(_term_residuals, x0, jac=_term_jacobian, args=(t,), bounds=bounds, x_scale="jac",
                             max_nfev=nfev, ftol=ftol, **kw)

    weights = np.ones(len(points))
    # an object standing on the plane stands on a face: its z axis along the normal, its yaw from the
    # footprint's axes or 45 deg from them (a partial view's footprint is an L, its axes may be diagonal)
    starts = list(_starts(points)) if plane is None else [_plane_start(points, plane, yaw) for yaw in (0.0, np.pi / 4)]
    # a short run from each start on a subsample chooses which axis is z; the best one runs on (soft-L1 at the
    # noise scale keeps outliers from pulling the fit before they have weights)
    sub = dict(pts=points[rng.choice(len(points), min(len(points), 300), replace=False)])
    if free is not None and not isinstance(free, np.ndarray) and len(free) > 3000:
        sub["rays"] = free.take(rng.choice(len(free), 3000, replace=False))

    def objective(x):  # every start's result against the free space active at that result, not at its start
        t = terms(x, np.ones(len(sub["pts"])), **sub)
        r = _term_residuals(x, t) / _scale(residual, noise_m, x)
        return float(np.sum(np.sqrt(1.0 + r**2) - 1.0))

    if start is None:
        x0 = min((solve(np.clip(x0, *bounds), np.ones(len(sub["pts"])), 15, **sub) for x0 in starts),
                 key=lambda sol: objective(sol.x)).x
    else:
        x0 = np.clip(np.asarray(start, float), *bounds)
    if free is not None and not isinstance(free, np.ndarray):  # the shape moves a little from here: far rays stay far
        free = free.take(_deepest_free(x0, free, 2 * free_reach_m + 0.005)[0])
    # from a given start (a part's prism, within a few mm) 40 evaluations reach what 150 did
    x, w = solve(x0, weights, 150 if start is None else 40).x, weights
    if free is not None and start is None:
        # the active set of the free space follows the moved shape (from a given start the shape moves
        # little, and each EMS solve below renews the set)
        x = solve(x, weights, 60).x
    if outliers == "ems":
        w_out, r_last = 0.1, None
        for _ in range(em_iterations):
            r = _residuals(x, points, np.ones(len(points)), "distance" if residual == "distance" else "radial")
            # the last solve moved no inlier's distance by a 50th of the noise: the weights would be those it
            # had, and another solve would not move it (a box's third solve moved its faces by 1 um)
            if r_last is not None and float(np.max(np.abs(r - r_last)[w > 0.5], initial=0.0)) < 0.02 * noise_m:
                break
            r_last = r
            sigma = max(noise_m / 2, float(np.sqrt(np.sum(w * r**2) / max(np.sum(w), 1.0))))
            radii, eps = _unpack(x)[:2]
            w_new = _inlier_weights(r, sigma, surface_area_estimate(radii, eps), outlier_density, w_out)
            if w_new.mean() < 0.5:
                break  # most points would be outliers: one surface does not explain them; keep the robust fit
            w = w_new
            w_out = float(np.clip(1.0 - w.mean(), 1e-3, 0.5))
            # Occam: of the shapes the points and the free space allow, the smallest (a face nobody saw
            # is where the last seen point is, not where noise on the seen faces would put it)
            shrink = float(np.sum(w)) * sigma**2 / float(np.mean(radii)) if free is not None else 0.0
            # ftol 1e-5: a step that lowers the cost (about n sigma^2 / 2) by less moves the shape by about
            # sigma / 300; with 1e-8 these solves crept on (a cylinder's yaw, which no point sees) to the
            # 30-evaluation cap, and 1e-5 changed the bench's block, wall, cylinder and dice by <= 0.01 mm
            x = solve(x, w, 30, robust=False, shrink=shrink, exact=True, ftol=1e-5).x
    radii, eps, p, R = _unpack(x)
    r = _residuals(x, points, np.ones(len(points)), "radial")
    inliers = w > 0.5
    rms = float(np.sqrt(np.mean(r[inliers] ** 2))) if inliers.any() else float("inf")
    dist = _surface_distance((points - p) @ R, _params(radii, eps))
    rms_d = float(np.sqrt(np.mean(dist[inliers] ** 2))) if inliers.any() else float("inf")
    return SuperquadricFit(radii=radii, eps=np.asarray(eps, float), p_WS=p, q_WS=from_rotation_matrix(R),
                           rms_radial_m=rms, rms_distance_m=rms_d, inlier_fraction=float(inliers.mean()), n_points=len(points),
                           seconds=time.process_time() - t0, weights=w)


def _scale(residual: str, noise_m: float, x0) -> float:
    if residual in ("radial", "distance"):
        return noise_m
    # the Solina residual near the surface is about sqrt(abc) * 2 d / r for a radial error d at radius r
    radii = np.exp(x0[:3])
    return float(np.sqrt(np.prod(radii)) * 2.0 * noise_m / np.min(radii))


def inflated_to_contain(fit: SuperquadricFit, p_W, *, outlier_sigmas: float = 4.0, dense_radius_m: float = 0.01,
                        dense_neighbours: int = 5, min_offset_m: float = 0.0, must_contain=None) -> SuperquadricFit:
    """The fit with every radius grown by one offset ``delta`` (m) so that the object's points lie inside it.

    Points farther outside than ``outlier_sigmas`` times the fit's RMS
    distance (floored at 0.5 mm) are outliers and not covered unless more
    than ``dense_neighbours`` other such points lie within ``dense_radius_m``
    (a part of the object that one superquadric does not follow). A
    common offset grows a thin shape by as much as a thick one (scaling the
    radii would grow a 60 cm wall by ten times its 3 cm thickness); it
    starts from the largest distance of the covered points and grows until each of
    them is on or inside the surface (gauge <= 1), and is at least
    ``min_offset_m`` (an unseen face is placed at the last point seen, which
    may be short of the true face by a pixel's footprint). ``must_contain``
    (m, 3) m: points in W covered however far out they lie (another shape's
    surface that this one must enclose).
    """
    points = np.asarray(p_W, float)
    R = Rotation.from_quat(np.roll(fit.q_WS, -1)).as_matrix()
    p_S = (points - fit.p_WS) @ R
    params = GaugeParams(fit.radii, fit.eps)
    r = _surface_distance(p_S, params)
    rms = fit.rms_distance_m if np.isfinite(fit.rms_distance_m) else float(np.sqrt(np.mean(r**2)))
    # a shape that does not explain its object (a non-convex jig's rim) must still cover it: the points it
    # leaves out are part of the object where they crowd together among themselves; outliers are sparse
    is_covered = r <= outlier_sigmas * max(rms, 5e-4)
    far = np.flatnonzero(~is_covered)
    if len(far) > dense_neighbours:
        crowd = cKDTree(points[far]).query_ball_point(points[far], dense_radius_m, return_length=True)
        is_covered[far[crowd > dense_neighbours]] = True
    covered = p_S[is_covered]
    if must_contain is not None:
        extra = (np.asarray(must_contain, float).reshape(-1, 3) - fit.p_WS) @ R
        covered = np.vstack([covered, extra])
        r, is_covered = np.concatenate([r, _surface_distance(extra, params)]), np.r_[is_covered, np.ones(len(extra), bool)]
    delta = max(float(r[is_covered].max(initial=0.0)), min_offset_m)
    for _ in range(40):
        if len(covered) == 0 or gauge(covered, GaugeParams(fit.radii + delta, fit.eps)).max() <= 1.0:
            break
        delta = max(1.25 * delta, 1e-4)
    return dataclasses.replace(fit, radii=fit.radii + delta)
