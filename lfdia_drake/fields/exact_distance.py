"""Exact distances between convex superquadrics, via support functions.

For a convex set K the support function is ``h_K(n) = max_{x in K} n.x``.
A superellipsoid's gauge is a nested norm (an l_{2/eps2} norm in the
scaled x-y plane inside an l_{2/eps1} norm with z), so its support function
is the nested *dual* norm with exponents ``q = p / (p - 1)``::

    h(n) = n.p_WS + || ( ||(a m_x, b m_y)||_{q2}, c m_z ) ||_{q1},  m = R_WS^T n

and the support point (the surface point with outward normal n) is its
gradient. With these closed forms:

* signed distance of two shapes A, B::

      sd = max_{|n| = 1}  -h_A(n) - h_B(-n)

  positive: the separation distance, every n giving a *certified lower
  bound* (a separating plane); negative: minus the penetration depth.
  The support points of the maximiser are the closest points, so their
  distance is an upper bound; :func:`signed_distance` returns both.
* clearance of a shape K inside a workspace W::

      t = min_{|n| = 1}  h_W(n) - h_K(n)

  (the largest ball radius that can be added to K staying inside W);
  negative when K sticks out, by that much along the worst normal.

Both are found by multi-start quasi-Newton on the sphere, started from the
best of a Fibonacci set of directions and the centre line.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from lfdia_drake.common.errors import InputError
from lfdia_drake.fields import exact_distance_fast as _fast
from lfdia_drake.fields import sphere_search as _search
from lfdia_drake.fields.exact_distance_fast import fibonacci_sphere  # noqa: F401  (public here)
from lfdia_drake.fields.superquadric import Superquadric

_Q_INF = 1e6  # dual exponents above this are treated as the max norm


def _dual_exponent(eps: float) -> float:
    p = 2.0 / eps
    return np.inf if p <= 1.0 + 1.0 / _Q_INF else p / (p - 1.0)


def _norm_and_grad(w, q):
    """l_q norm over the last axis of (..., k) and its gradient; q may be inf."""
    aw = np.abs(w)
    m = aw.max(axis=-1)
    ms = np.where(m > 0.0, m, 1.0)
    if np.isinf(q):
        g = np.where(aw >= m[..., None], 1.0, 0.0) * np.sign(w)
        g = g / np.maximum(np.count_nonzero(g, axis=-1), 1)[..., None]
        return m, g
    r = aw / ms[..., None]
    s = np.sum(r**q, axis=-1)
    norm = ms * s ** (1.0 / q)
    g = np.sign(w) * (r / s[..., None] ** (1.0 / q)) ** (q - 1.0)
    return np.where(m > 0.0, norm, 0.0), g


def support(shape: Superquadric, n_W):
    """Support function and support point of ``shape`` for directions (k, 3).

    Returns ``h`` (k,) m and ``x`` (k, 3) m (world surface points with
    outward normal ``n_W``). ``n_W`` need not be unit (h is degree 1).
    """
    n_W = np.atleast_2d(np.asarray(n_W, dtype=float))
    R = shape.R_WS
    w = (n_W @ R) * shape.radii
    q1, q2 = _dual_exponent(shape.eps[0]), _dual_exponent(shape.eps[1])
    alpha, g12 = _norm_and_grad(w[:, :2], q2)
    outer, g_out = _norm_and_grad(np.stack([alpha, w[:, 2]], axis=-1), q1)
    grad_w = np.concatenate([g_out[:, :1] * g12, g_out[:, 1:]], axis=-1)
    x_S = grad_w * shape.radii
    return n_W @ shape.p_WS + outer, x_S @ R.T + shape.p_WS


class _SupportValue:
    """Scalar support function ``h(n)`` of one shape for one direction (fast path)."""

    def __init__(self, shape: Superquadric):
        self.Rt = [list(map(float, row)) for row in shape.R_WS.T]
        self.r = list(map(float, shape.radii))
        self.p = list(map(float, shape.p_WS))
        self.q1, self.q2 = _dual_exponent(shape.eps[0]), _dual_exponent(shape.eps[1])

    @staticmethod
    def _norm(a, b, q):
        a, b = abs(a), abs(b)
        m = a if a > b else b
        if m == 0.0 or q == np.inf:
            return m
        return m * ((a / m) ** q + (b / m) ** q) ** (1.0 / q)

    def __call__(self, n) -> float:
        x, y, z = n
        Rt, r = self.Rt, self.r
        w0 = (Rt[0][0] * x + Rt[0][1] * y + Rt[0][2] * z) * r[0]
        w1 = (Rt[1][0] * x + Rt[1][1] * y + Rt[1][2] * z) * r[1]
        w2 = (Rt[2][0] * x + Rt[2][1] * y + Rt[2][2] * z) * r[2]
        return x * self.p[0] + y * self.p[1] + z * self.p[2] + self._norm(self._norm(w0, w1, self.q2), w2, self.q1)


@dataclass
class DistanceResult:
    """Signed distance (m) and the points and normal that certify it.

    ``distance`` is the dual (lower) bound ``-h_A(n) - h_B(-n)``;
    ``upper_bound`` the distance of the support points ``point_A``,
    ``point_B`` (only meaningful when separated); ``normal`` points from A
    to B. ``gap = upper_bound - distance`` measures convergence.
    """

    distance: float
    upper_bound: float
    point_A: np.ndarray
    point_B: np.ndarray
    normal: np.ndarray

    @property
    def gap(self) -> float:
        return self.upper_bound - self.distance


def _maximise_on_sphere(f_and_grad, starts, n_starts, f_scalar, *, polish_only: bool = False):
    """Maximise f over unit vectors.

    ``f_and_grad(n (k,3)) -> (f (k,), grad (k,3))``; ``f_scalar(n (3,))`` the
    same value for one direction. Quasi-Newton from the ``n_starts`` best
    ``starts`` (skipped with ``polish_only``), then Nelder-Mead polishing.
    """
    f0, _ = f_and_grad(starts)
    order = np.argsort(-f0)[: (0 if polish_only else n_starts)]
    best = int(np.argmax(f0))
    best_n, best_f = starts[best], f0[best]

    def neg(v):
        nv = np.linalg.norm(v)
        n = v / nv
        f, g = f_and_grad(n[None, :])
        gv = (g[0] - n * (n @ g[0])) / nv
        return -f[0], -gv

    for i in order:
        res = minimize(neg, starts[i], jac=True, method="BFGS", options={"gtol": 1e-10, "maxiter": 200})
        n = res.x / np.linalg.norm(res.x)
        f = f_and_grad(n[None, :])[0][0]
        if f > best_f:
            best_f, best_n = f, n
    # Polish in a tangent chart with Nelder-Mead: box-like shapes (eps ~ 0.1)
    # make f nearly non-smooth at the optimum, where BFGS stops early.
    e1 = np.cross(best_n, [1.0, 0.0, 0.0] if abs(best_n[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(best_n, e1)

    def chart(uv):
        v = best_n + uv[0] * e1 + uv[1] * e2
        return v / np.linalg.norm(v)

    res = minimize(lambda uv: -f_scalar(chart(uv)), np.zeros(2), method="Nelder-Mead",
                   options={"xatol": 1e-8, "fatol": 1e-11, "initial_simplex": [[0, 0], [1e-3, 0], [0, 1e-3]],
                            "maxiter": 400})
    if -res.fun > best_f:
        best_f, best_n = float(-res.fun), chart(res.x)
    return best_n, best_f


def _min_norm_point(P):
    """Min-norm point of conv(P) for P (k<=4, 3): (x (3,), weights (k,))."""
    k = len(P)
    best_x, best_w, best_n = None, None, np.inf
    for mask in range(1, 1 << k):
        idx = [i for i in range(k) if mask >> i & 1]
        Q = P[idx]
        m = len(idx)
        kkt = np.zeros((m + 1, m + 1))
        kkt[:m, :m] = Q @ Q.T
        kkt[:m, m] = kkt[m, :m] = 1.0
        rhs = np.zeros(m + 1)
        rhs[m] = 1.0
        sol, *_ = np.linalg.lstsq(kkt, rhs, rcond=1e-13)
        lam = sol[:m]
        if np.any(lam < -1e-12) or abs(lam.sum() - 1.0) > 1e-9:
            continue
        x = lam @ Q
        nx = float(x @ x)
        if nx < best_n - 1e-18:
            w = np.zeros(k)
            w[idx] = lam
            best_x, best_w, best_n = x, w, nx
    return best_x, best_w


def _gjk(A, B, d0, tol, max_iter):
    """GJK on M = A - B; returns (lower, upper, point_A, point_B, normal) or None on overlap."""
    def s_M(v):
        _, xa = support(A, -v)
        _, xb = support(B, v)
        return xa[0] - xb[0], xa[0], xb[0]

    m, a, b = s_M(-d0)
    simplex, pa, pb = [m], [a], [b]
    x, lam = m, np.array([1.0])
    lower = -np.inf
    for _ in range(max_iter):
        nx = np.linalg.norm(x)
        if nx < 1e-12:
            return None
        w, a, b = s_M(x)
        lower = max(lower, float(w @ x) / nx)
        if nx - lower <= tol:
            break
        simplex.append(w), pa.append(a), pb.append(b)
        x, lam = _min_norm_point(np.array(simplex))
        keep = lam > 0.0
        simplex = [p for p, k in zip(simplex, keep) if k]
        pa = [p for p, k in zip(pa, keep) if k]
        pb = [p for p, k in zip(pb, keep) if k]
        lam = lam[keep]
    point_A, point_B = lam @ np.array(pa), lam @ np.array(pb)
    nx = np.linalg.norm(x)
    if lower <= 0.0 and nx < tol:
        return None
    return lower, float(nx), point_A, point_B, -x / nx


BACKENDS = ("fast", "reference")
REFERENCE_SCAN, REFERENCE_STARTS = 400, 4  # reference: scan size, local searches from its best
FAST_SCAN, FAST_STARTS = 48, 5  # fast: scan size, local searches from its best (distinct basins)
WARM_SCAN = 20  # scan size (both backends) beside a warm start; one local search
_NO_WARM = np.zeros(3)


def _fast_scan(n_samples, warm_start):
    return n_samples or (FAST_SCAN if warm_start is None else WARM_SCAN)


def _fast_starts(n_starts, warm_start):
    return 1 if warm_start is not None else (n_starts or FAST_STARTS)


def signed_distance(A: Superquadric, B: Superquadric, *, tol: float = 1e-9, max_iter: int = 200,
                    n_samples: int | None = None, n_starts: int | None = None, warm_start=None,
                    backend: str = "fast") -> DistanceResult:
    """Exact signed distance between convex superquadrics A and B (m).

    Separated shapes: GJK on the Minkowski difference with the closed-form
    support maps, to ``upper_bound - distance <= tol`` (m). Overlapping
    shapes: the penetration depth by maximising the dual bound over the
    sphere (multi-start local search), returned negative. ``warm_start``
    (3,): a normal from a nearby configuration. ``distance`` is always a
    certified lower bound (a dual value). ``backend``: "fast" (compiled,
    :mod:`lfdia_drake.fields.exact_distance_fast` and
    :mod:`lfdia_drake.fields.sphere_search`) or "reference" (NumPy and
    SciPy, the original implementation the fast one is tested against).
    ``n_samples``: scan directions (default: fast ``FAST_SCAN``, reference
    ``REFERENCE_SCAN``; ``WARM_SCAN`` beside a warm start); ``n_starts``:
    local searches (fast: from the best distinct basins; reference: from
    the best directions; one beside a warm start).
    """
    if backend == "fast":
        c = B.p_WS - A.p_WS
        d0 = np.asarray(warm_start, float) if warm_start is not None else (
            c if np.linalg.norm(c) > 0 else np.array([1.0, 0.0, 0.0]))
        out = np.empty(12)
        scan = _fast.fibonacci_cached(_fast_scan(n_samples, warm_start))
        _search.sd_kernel(_fast.packed(A), _fast.packed(B), d0 / np.linalg.norm(d0), scan,
                          _fast_starts(n_starts, warm_start), float(tol), int(max_iter), out)
        return DistanceResult(distance=float(out[0]), upper_bound=float(out[1]), point_A=out[5:8].copy(),
                              point_B=out[8:11].copy(), normal=out[2:5].copy())
    if backend != "reference":
        raise InputError(f"backend must be one of {BACKENDS}; got {backend!r}")
    c = B.p_WS - A.p_WS
    d0 = np.asarray(warm_start, float) if warm_start is not None else (c if np.linalg.norm(c) > 0 else np.array([1.0, 0, 0]))
    res = _gjk(A, B, d0 / np.linalg.norm(d0), tol, max_iter)
    if res is not None and res[0] > 0.0:
        return DistanceResult(distance=res[0], upper_bound=res[1], point_A=res[2], point_B=res[3], normal=res[4])

    def f_and_grad(n):
        hA, xA = support(A, n)
        hB, xB = support(B, -n)
        return -hA - hB, xB - xA

    hA, hB = _SupportValue(A), _SupportValue(B)
    n_samples, n_starts = n_samples or REFERENCE_SCAN, n_starts or REFERENCE_STARTS
    starts = _starts(c, n_samples, warm_start)
    n, f = _maximise_on_sphere(f_and_grad, starts, 1 if warm_start is not None else n_starts,
                               lambda n: -hA(n) - hB(-n))
    _, xA = support(A, n)
    _, xB = support(B, -n)
    return DistanceResult(distance=float(min(f, 0.0)), upper_bound=float(np.linalg.norm(xB[0] - xA[0])),
                          point_A=xA[0], point_B=xB[0], normal=n)


def containment_clearance(K: Superquadric, W: Superquadric, *, n_samples: int | None = None, n_starts: int | None = None,
                          warm_start=None, backend: str = "fast"):
    """Clearance (m) of K inside W: > 0 inside with margin, < 0 sticking out.

    Returns ``(clearance, normal)``; the normal is W's outward normal where
    the margin is smallest. ``warm_start``, ``n_samples``, ``n_starts`` and
    ``backend`` as in :func:`signed_distance`. Every direction gives an *upper* bound on the
    clearance; for a certified lower bound see
    :class:`lfdia_drake.fields.exact_field.InnerPolytope`.
    """
    if backend == "fast":
        out = np.empty(12)
        scan = _fast.fibonacci_cached(_fast_scan(n_samples, warm_start))
        use_warm = warm_start is not None
        warm = np.asarray(warm_start, float) if use_warm else _NO_WARM
        _search.search(1, _fast.packed(K), _fast.packed(W), K.p_WS - W.p_WS, warm, use_warm, scan,
                       _fast_starts(n_starts, warm_start), _search.NEAR, out)
        return float(-out[0]), out[2:5].copy()
    if backend != "reference":
        raise InputError(f"backend must be one of {BACKENDS}; got {backend!r}")

    def f_and_grad(n):
        hW, xW = support(W, n)
        hK, xK = support(K, n)
        return -(hW - hK), -(xW - xK)

    hW, hK = _SupportValue(W), _SupportValue(K)
    n_samples, n_starts = n_samples or REFERENCE_SCAN, n_starts or REFERENCE_STARTS
    starts = _starts(K.p_WS - W.p_WS, n_samples, warm_start)
    n, f = _maximise_on_sphere(f_and_grad, starts, n_starts, lambda n: hK(n) - hW(n),
                               polish_only=warm_start is not None)
    return float(-f), n


def _starts(centre_line, n_samples, warm_start):
    if warm_start is not None:
        w = np.asarray(warm_start, dtype=float).reshape(1, 3)
        return np.vstack([w / np.linalg.norm(w), fibonacci_sphere(20)])
    starts = fibonacci_sphere(n_samples)
    nc = np.linalg.norm(centre_line)
    return np.vstack([centre_line / nc, starts]) if nc > 0 else starts
