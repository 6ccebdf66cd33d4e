"""Compiled kernels of the exact superquadric distances (numba).

Same mathematics as :mod:`lfdia_drake.fields.exact_distance` (closed-form
support maps and GJK for separated shapes here; the maximisation of the
dual bound over the unit sphere for overlap and containment in
:mod:`lfdia_drake.fields.sphere_search`), written as scalar loops that
numba compiles to machine code: one query then costs a few microseconds
instead of milliseconds of NumPy/SciPy call overhead (the work per query is
a few hundred support evaluations, each four powers, about 150 ns; so
overhead, not arithmetic, dominated). Why numba rather than a vectorised NumPy pass: GJK
and the local search are sequential per query, and the field asks one query
per shape per control step, where batching does not help.

A shape is packed as a (17,) float array ``[p_WS (3), R_WS row-major (9),
radii (3), q1, q2]`` with the dual exponents ``q = p / (p - 1)``, ``p =
2/eps`` (``Q_INF`` for the max norm); see :func:`pack`.

Results (:func:`gjk` here, ``sd_kernel`` and ``search`` there) are written
into a (12,) array: ``[value, upper, normal (3), point_A (3), point_B (3),
flag]``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from lfdia_drake.fields import compile_notice

compile_notice.install()  # a cold numba cache says so before its silent minute

Q_INF = 1e300  # dual exponent standing for the max norm (eps = 2)
_Q_MAX = 1e6  # dual exponents above this are treated as the max norm


def pack(shape) -> np.ndarray:
    """(17,) array of a :class:`~lfdia_drake.fields.superquadric.Superquadric`."""
    out = np.empty(17)
    out[:3] = shape.p_WS
    out[3:12] = shape.R_WS.reshape(9)
    out[12:15] = shape.radii
    for k in range(2):
        p = 2.0 / shape.eps[k]
        out[15 + k] = Q_INF if p <= 1.0 + 1.0 / _Q_MAX else p / (p - 1.0)
    return out


@njit(cache=True)
def _norm2(a, b, q):
    """l_q norm of (a, b) and its gradient: (norm, g_a, g_b)."""
    aa, ab = abs(a), abs(b)
    m = aa if aa > ab else ab
    if m == 0.0:
        return 0.0, 0.0, 0.0
    sa = 1.0 if a > 0 else (-1.0 if a < 0 else 0.0)
    sb = 1.0 if b > 0 else (-1.0 if b < 0 else 0.0)
    if q >= _Q_MAX:
        if aa > ab:
            return m, sa, 0.0
        if ab > aa:
            return m, 0.0, sb
        return m, 0.5 * sa, 0.5 * sb
    ra, rb = aa / m, ab / m
    pa, pb = ra ** q, rb ** q
    s = pa + pb
    sq = s ** (1.0 / q)
    # (r / sq)^(q-1) = (r^q / r) sq / s: no further powers
    k = sq / s
    ga = sa * (pa / ra) * k if ra > 0.0 else 0.0
    gb = sb * (pb / rb) * k if rb > 0.0 else 0.0
    return m * sq, ga, gb


@njit(cache=True)
def support(S, n0, n1, n2, x):
    """Support function h_S(n) (returned) and support point into x[0:3]."""
    m0 = S[3] * n0 + S[6] * n1 + S[9] * n2  # R^T n
    m1 = S[4] * n0 + S[7] * n1 + S[10] * n2
    m2 = S[5] * n0 + S[8] * n1 + S[11] * n2
    alpha, ga, gb = _norm2(m0 * S[12], m1 * S[13], S[16])
    outer, go0, go1 = _norm2(alpha, m2 * S[14], S[15])
    xs0 = go0 * ga * S[12]
    xs1 = go0 * gb * S[13]
    xs2 = go1 * S[14]
    x[0] = S[3] * xs0 + S[4] * xs1 + S[5] * xs2 + S[0]
    x[1] = S[6] * xs0 + S[7] * xs1 + S[8] * xs2 + S[1]
    x[2] = S[9] * xs0 + S[10] * xs1 + S[11] * xs2 + S[2]
    return n0 * S[0] + n1 * S[1] + n2 * S[2] + outer


@njit(cache=True)
def _min_norm(P, k, lam, x, E, G, r, mu):
    """Min-norm point of conv(P[:k]) (k <= 4) by trying every face: into x (3,),
    its weights into lam (4,). E (3, 3), G (3, 3), r (3,), mu (3,) are scratch."""
    best = 1e300
    idx = np.zeros(4, np.int64)
    for mask in range(1, 1 << k):
        m = 0
        for i in range(k):
            if mask >> i & 1:
                idx[m] = i
                m += 1
        i0 = idx[0]
        # y = P0 + sum_j mu_j (Pj - P0); normal equations G mu = -E^T P0
        for a in range(m - 1):
            for c in range(3):
                E[a, c] = P[idx[a + 1], c] - P[i0, c]
        for a in range(m - 1):
            r[a] = -(E[a, 0] * P[i0, 0] + E[a, 1] * P[i0, 1] + E[a, 2] * P[i0, 2])
            for b in range(m - 1):
                G[a, b] = E[a, 0] * E[b, 0] + E[a, 1] * E[b, 1] + E[a, 2] * E[b, 2]
        if not _solve(G, r, m - 1, mu):
            continue
        l0 = 1.0
        feasible = True
        for a in range(m - 1):
            l0 -= mu[a]
            if mu[a] < -1e-12:
                feasible = False
        if l0 < -1e-12 or not feasible:
            continue
        y0, y1, y2 = P[i0, 0], P[i0, 1], P[i0, 2]
        for a in range(m - 1):
            y0 += mu[a] * E[a, 0]
            y1 += mu[a] * E[a, 1]
            y2 += mu[a] * E[a, 2]
        ny = y0 * y0 + y1 * y1 + y2 * y2
        if ny < best - 1e-18:
            best = ny
            x[0], x[1], x[2] = y0, y1, y2
            for i in range(4):
                lam[i] = 0.0
            lam[i0] = max(l0, 0.0)
            for a in range(m - 1):
                lam[idx[a + 1]] = max(mu[a], 0.0)


@njit(cache=True)
def _solve(A, b, m, out):
    """Solve the m x m (m <= 3) system A out = b in place (A, b overwritten) by
    Gaussian elimination with partial pivoting; False if singular."""
    if m == 0:
        return True
    scale = 0.0
    for i in range(m):
        scale = max(scale, abs(A[i, i]))
    if scale == 0.0:
        return False
    for c in range(m):
        piv = c
        for i in range(c + 1, m):
            if abs(A[i, c]) > abs(A[piv, c]):
                piv = i
        if abs(A[piv, c]) <= 1e-13 * scale:
            return False
        if piv != c:
            for j in range(m):
                A[c, j], A[piv, j] = A[piv, j], A[c, j]
            b[c], b[piv] = b[piv], b[c]
        for i in range(c + 1, m):
            f = A[i, c] / A[c, c]
            for j in range(c, m):
                A[i, j] -= f * A[c, j]
            b[i] -= f * b[c]
    for i in range(m - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, m):
            s -= A[i, j] * out[j]
        out[i] = s / A[i, i]
    return True


@njit(cache=True)
def gjk(A, B, d0, tol, max_iter, out):
    """GJK on A - B from direction d0. Returns True (separated) with
    ``out = [lower, upper, normal A->B, point_A, point_B]``, False on overlap."""
    simplex = np.zeros((4, 3))
    pa = np.zeros((4, 3))
    pb = np.zeros((4, 3))
    lam = np.zeros(4)
    xa = np.zeros(3)
    xb = np.zeros(3)
    x = np.zeros(3)
    E = np.zeros((3, 3))
    G = np.zeros((3, 3))
    r = np.zeros(3)
    mu = np.zeros(3)
    support(A, d0[0], d0[1], d0[2], xa)
    support(B, -d0[0], -d0[1], -d0[2], xb)
    for c in range(3):
        simplex[0, c] = xa[c] - xb[c]
        pa[0, c], pb[0, c], x[c] = xa[c], xb[c], simplex[0, c]
    k = 1
    lam[0] = 1.0
    lower = -1e300
    for _ in range(max_iter):
        nx = math.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
        if nx < 1e-12:
            return False
        support(A, -x[0], -x[1], -x[2], xa)
        support(B, x[0], x[1], x[2], xb)
        lw = ((xa[0] - xb[0]) * x[0] + (xa[1] - xb[1]) * x[1] + (xa[2] - xb[2]) * x[2]) / nx
        if lw > lower:
            lower = lw
        if nx - lower <= tol or k == 4:  # converged (k == 4: numerical stall, keep the bounds)
            break
        for c in range(3):
            simplex[k, c] = xa[c] - xb[c]
            pa[k, c], pb[k, c] = xa[c], xb[c]
        k += 1
        _min_norm(simplex, k, lam, x, E, G, r, mu)
        j = 0
        for i in range(k):
            if lam[i] > 0.0:
                for c in range(3):
                    simplex[j, c], pa[j, c], pb[j, c] = simplex[i, c], pa[i, c], pb[i, c]
                lam[j] = lam[i]
                j += 1
        k = j
    nx = math.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
    if lower <= 0.0:
        return False
    out[0], out[1] = lower, nx
    for c in range(3):
        out[2 + c] = -x[c] / nx
        sa = 0.0
        sb = 0.0
        for i in range(k):
            sa += lam[i] * pa[i, c]
            sb += lam[i] * pb[i, c]
        out[5 + c], out[8 + c] = sa, sb
    return True


def fibonacci_sphere(k: int) -> np.ndarray:
    """k roughly uniform unit vectors (k, 3)."""
    i = np.arange(k) + 0.5
    z = 1.0 - 2.0 * i / k
    phi = np.pi * (1.0 + 5.0**0.5) * i
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)


_FIB = {}


def fibonacci_cached(k: int) -> np.ndarray:
    """:func:`fibonacci_sphere` (k, 3), computed once per k (do not modify)."""
    if k not in _FIB:
        _FIB[k] = np.ascontiguousarray(fibonacci_sphere(k))
    return _FIB[k]


def start_directions(centre_line, n_samples, warm_start):
    """Start directions of the sphere search: the warm start and 20 more, or the
    centre line and ``n_samples`` Fibonacci directions."""
    if warm_start is not None:
        w = np.asarray(warm_start, dtype=float).reshape(1, 3)
        return np.vstack([w / np.linalg.norm(w), fibonacci_cached(20)])
    nc = float(np.linalg.norm(centre_line))
    fib = fibonacci_cached(n_samples)
    return np.vstack([centre_line / nc, fib]) if nc > 0 else np.ascontiguousarray(fib)


def packed(shape) -> np.ndarray:
    """:func:`pack` of a shape, cached on the (frozen) shape object."""
    p = shape.__dict__.get("_packed")
    if p is None:
        p = pack(shape)
        object.__setattr__(shape, "_packed", p)
    return p
