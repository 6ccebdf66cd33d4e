"""One superquadric fitted to the points of one object, robust to noise and outliers.

The residual of a point is its *radial distance* to the surface: along the
ray from the shape's centre through the point, ``d = |p_S| (1 - 1/rho(p_S))``
(m), with ``rho`` the gauge of :mod:`lfdia_drake.fields.superquadric`
(``rho = F^(eps1/2)``, erratum 1). It is metres, so noise and tolerances
read directly, and it is the residual the thesis' radial distances use.
Solina and Bajcsy (1990) minimise ``sqrt(abc) (F^eps1 - 1)`` instead: that
residual is unitless and weighs points by where they are on the shape, and
it is kept here (``residual="solina"``) to be measured against.

Outliers are handled the way the EMS method of Liu et al. (CVPR 2022)
models them: each point is an inlier with a Gaussian radial error of
variance sigma^2 or an outlier uniform over the cloud's bounding box; an
expectation step gives every point its inlier probability and the next
least-squares step weighs its residual by it (``outliers="ems"``).
Starting values come from the cloud's principal axes; the three choices of
which principal axis is the shape's z (the eps1 axis) are tried and the
lowest weighted cost kept.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
from scipy.optimize import least_squares
from scipy.special import beta as beta_function
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from lfdia_drake.common.errors import PointCloudError
from lfdia_drake.common.rotations import from_rotation_matrix, left_jacobian
from lfdia_drake.fields.superquadric import GaugeParams, gauge

EPS_BOUNDS = (0.05, 1.9)  # convex shapes, away from the sharp limits where the gauge is stiff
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


def _unpack(x):
    return np.exp(x[:3]), x[3:5], x[5:8], Rotation.from_rotvec(x[8:11]).as_matrix()


def _residuals(x, points, weights, kind):
    radii, eps, p, R = _unpack(x)
    p_S = (points - p) @ R
    params = GaugeParams(radii, eps)
    r = _radial(p_S, params) if kind == "radial" else _solina(p_S, params, radii)
    return np.sqrt(weights) * r


def _radial_jacobian(x, points, weights, kind):
    """d(residual)/dx (n, 11) of the radial residual: closed form but for the two exponents.

    With ``p_S = R^T (p_W - p)``, ``R = Exp(r)``: ``d p_S / d r = [p_S]x J_r(r)``
    (right Jacobian ``J_r(r) = J_l(r)^T``); the gauge is homogeneous in
    ``p_S / radii``, so ``d rho / d log a_j = -(d rho / d p_S)_j p_S_j``.
    """
    radii, eps, p, R = _unpack(x)
    p_S = (points - p) @ R
    params = GaugeParams(radii, eps)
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
        J[:, 3 + j] = (n * (1.0 - 1.0 / np.maximum(gauge(p_S, GaugeParams(radii, e)), 1e-12)) - d) / h
    J[:, 5:8] = -dd_dpS @ R.T
    J[:, 8:11] = np.cross(dd_dpS, p_S) @ left_jacobian(x[8:11]).T
    return np.sqrt(weights)[:, None] * J


def _jacobian(kind):
    return _radial_jacobian if kind == "radial" else "2-point"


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


def _bounds():
    lo = np.concatenate([np.log([SIZE_BOUNDS_M[0]] * 3), [EPS_BOUNDS[0]] * 2, [-np.inf] * 6])
    hi = np.concatenate([np.log([SIZE_BOUNDS_M[1]] * 3), [EPS_BOUNDS[1]] * 2, [np.inf] * 6])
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


def fit_superquadric(p_W, *, residual: str = "radial", outliers: str = "ems", noise_m: float = 0.002,
                     em_iterations: int = 3, max_points: int = 1000, seed: int = 0) -> SuperquadricFit:
    """Fit one superquadric to the points ``p_W`` (n, 3) m of one object.

    Parameters
    ----------
    residual : "radial" (m, default) or "solina" (Solina-Bajcsy's ``sqrt(abc)(F^eps1 - 1)``).
    outliers : "ems" (inlier weights re-estimated ``em_iterations`` times) or
        "none" (plain least squares).
    noise_m : prior radial noise (m): the robust loss's scale and sigma's floor.
    max_points : a larger cloud is subsampled (seeded) to this many points.

    Raises
    ------
    PointCloudError
        Fewer than :data:`MIN_POINTS` finite points, or an unknown option.
    """
    if residual not in ("radial", "solina"):
        raise PointCloudError(f"residual must be 'radial' or 'solina'; got {residual!r}")
    if outliers not in ("ems", "none"):
        raise PointCloudError(f"outliers must be 'ems' or 'none'; got {outliers!r}")
    t0 = time.process_time()
    points = np.asarray(p_W, float)
    points = points[np.all(np.isfinite(points), axis=1)] if points.ndim == 2 and points.shape[1:] == (3,) else None
    if points is None or len(points) < MIN_POINTS:
        raise PointCloudError(f"an object needs >= {MIN_POINTS} finite points (n, 3) to be fitted; "
                              f"got {0 if points is None else len(points)}")
    if len(points) > max_points:
        points = points[np.random.default_rng(seed).choice(len(points), max_points, replace=False)]
    extent = np.ptp(points, axis=0)
    outlier_density = 1.0 / float(np.prod(np.maximum(extent, 1e-3)))
    bounds = _bounds()
    weights = np.ones(len(points))
    def robust(x0, nfev):
        # soft-L1 at the noise scale keeps outliers from pulling the fit before they have weights
        return least_squares(_residuals, x0, jac=_jacobian(residual), args=(points, weights, residual),
                             bounds=bounds, loss="soft_l1", f_scale=_scale(residual, noise_m, x0), x_scale="jac",
                             max_nfev=nfev)

    # a short run from each start chooses which principal axis is z; the best one runs on
    best = min((robust(x0, 15) for x0 in _starts(points)), key=lambda sol: sol.cost)
    x, w = robust(best.x, 150).x, weights
    if outliers == "ems":
        w_out = 0.1
        for _ in range(em_iterations):
            r = _residuals(x, points, np.ones(len(points)), "radial")
            sigma = max(noise_m / 2, float(np.sqrt(np.sum(w * r**2) / max(np.sum(w), 1.0))))
            radii, eps = _unpack(x)[:2]
            w_new = _inlier_weights(r, sigma, surface_area_estimate(radii, eps), outlier_density, w_out)
            if w_new.mean() < 0.5:
                break  # most points would be outliers: one surface does not explain them; keep the robust fit
            w = w_new
            w_out = float(np.clip(1.0 - w.mean(), 1e-3, 0.5))
            x = least_squares(_residuals, x, jac=_jacobian(residual), args=(points, w, residual), bounds=bounds,
                              x_scale="jac", max_nfev=30).x
    radii, eps, p, R = _unpack(x)
    r = _residuals(x, points, np.ones(len(points)), "radial")
    inliers = w > 0.5
    rms = float(np.sqrt(np.mean(r[inliers] ** 2))) if inliers.any() else float("inf")
    dist = _surface_distance((points - p) @ R, GaugeParams(radii, eps))
    rms_d = float(np.sqrt(np.mean(dist[inliers] ** 2))) if inliers.any() else float("inf")
    return SuperquadricFit(radii=radii, eps=np.asarray(eps, float), p_WS=p, q_WS=from_rotation_matrix(R),
                           rms_radial_m=rms, rms_distance_m=rms_d, inlier_fraction=float(inliers.mean()), n_points=len(points),
                           seconds=time.process_time() - t0, weights=w)


def _scale(residual: str, noise_m: float, x0) -> float:
    if residual == "radial":
        return noise_m
    # the Solina residual near the surface is about sqrt(abc) * 2 d / r for a radial error d at radius r
    radii = np.exp(x0[:3])
    return float(np.sqrt(np.prod(radii)) * 2.0 * noise_m / np.min(radii))


def inflated_to_contain(fit: SuperquadricFit, p_W, *, outlier_sigmas: float = 4.0, dense_radius_m: float = 0.01,
                        dense_neighbours: int = 5) -> SuperquadricFit:
    """The fit with every radius grown by one offset ``delta`` (m) so that the object's points lie inside it.

    Points farther outside than ``outlier_sigmas`` times the fit's RMS
    distance (floored at 0.5 mm) are outliers and not covered unless more
    than ``dense_neighbours`` other such points lie within ``dense_radius_m``
    (a part of the object that one superquadric does not follow). A
    common offset grows a thin shape by as much as a thick one (scaling the
    radii would grow a 60 cm wall by ten times its 3 cm thickness); it
    starts from the largest distance of the covered points and grows until each of
    them is on or inside the surface (gauge <= 1).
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
    delta = float(r[is_covered].max(initial=0.0))
    for _ in range(40):
        if len(covered) == 0 or gauge(covered, GaugeParams(fit.radii + delta, fit.eps)).max() <= 1.0:
            break
        delta = max(1.25 * delta, 1e-4)
    return dataclasses.replace(fit, radii=fit.radii + delta)
