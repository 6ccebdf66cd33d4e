"""Compiled kernels of the exact superquadric distances (numba).

Same mathematics as :mod:`lfdia_drake.fields.exact_distance` (closed-form
support maps, GJK for separated shapes, maximisation of the dual bound over
the unit sphere for overlap and containment), written as scalar loops that
numba compiles to machine code: one query then costs a few microseconds
instead of milliseconds of NumPy/SciPy call overhead (the work per query is
a few hundred support evaluations of ~20 flops each, so overhead, not
arithmetic, dominated). Why numba rather than a vectorised NumPy pass: GJK
and the local search are sequential per query, and the field asks one query
per shape per control step, where batching does not help.

A shape is packed as a (17,) float array ``[p_WS (3), R_WS row-major (9),
radii (3), q1, q2]`` with the dual exponents ``q = p / (p - 1)``, ``p =
2/eps`` (``Q_INF`` for the max norm); see :func:`pack`.

Results (:func:`sd_kernel`, :func:`containment_kernel`) are written into a
(12,) array: ``[value, upper, normal (3), point_A (3), point_B (3), flag]``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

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


@njit(cache=True)
def _objective(mode, A, B, n0, n1, n2, xa, xb, grad):
    """Dual objective f(n) to maximise and its gradient (ambient, into grad).

    mode 0 (overlap):     f = -h_A(n) - h_B(-n),  grad = x_B(-n) - x_A(n)
    mode 1 (containment): f =  h_A(n) - h_B(n),   grad = x_A(n) - x_B(n)   (A inside B)
    """
    if mode == 0:
        f = -support(A, n0, n1, n2, xa) - support(B, -n0, -n1, -n2, xb)
        for c in range(3):
            grad[c] = xb[c] - xa[c]
    else:
        f = support(A, n0, n1, n2, xa) - support(B, n0, n1, n2, xb)
        for c in range(3):
            grad[c] = xa[c] - xb[c]
    return f


@njit(cache=True)
def _chart(n, e1, e2, u, v, out):
    out[0] = n[0] + u * e1[0] + v * e2[0]
    out[1] = n[1] + u * e1[1] + v * e2[1]
    out[2] = n[2] + u * e1[2] + v * e2[2]
    s = math.sqrt(out[0] ** 2 + out[1] ** 2 + out[2] ** 2)
    out[0] /= s
    out[1] /= s
    out[2] /= s
    return s


@njit(cache=True)
def _frame(n, e1, e2):
    if abs(n[0]) < 0.9:
        a0, a1, a2 = 1.0, 0.0, 0.0
    else:
        a0, a1, a2 = 0.0, 1.0, 0.0
    e1[0] = n[1] * a2 - n[2] * a1
    e1[1] = n[2] * a0 - n[0] * a2
    e1[2] = n[0] * a1 - n[1] * a0
    s = math.sqrt(e1[0] ** 2 + e1[1] ** 2 + e1[2] ** 2)
    e1[0] /= s
    e1[1] /= s
    e1[2] /= s
    e2[0] = n[1] * e1[2] - n[2] * e1[1]
    e2[1] = n[2] * e1[0] - n[0] * e1[2]
    e2[2] = n[0] * e1[1] - n[1] * e1[0]


@njit(cache=True)
def _chart_grad(mode, A, B, n0, e1, e2, u0, u1, m, xa, xb, g):
    """f and its gradient in the chart u -> normalize(n0 + u0 e1 + u1 e2); m gets the direction."""
    s = _chart(n0, e1, e2, u0, u1, m)
    f = _objective(mode, A, B, m[0], m[1], m[2], xa, xb, g)
    gm = g[0] * m[0] + g[1] * m[1] + g[2] * m[2]
    t0, t1, t2 = g[0] - gm * m[0], g[1] - gm * m[1], g[2] - gm * m[2]
    return f, (t0 * e1[0] + t1 * e1[1] + t2 * e1[2]) / s, (t0 * e2[0] + t1 * e2[1] + t2 * e2[2]) / s


@njit(cache=True)
def _local_max(mode, A, B, n, f, n_iter):
    """Improve a unit direction n (in place): BFGS in a tangent chart around
    n (re-centred when the step leaves it), then a compass search; returns f."""
    xa = np.zeros(3)
    xb = np.zeros(3)
    g = np.zeros(3)
    e1 = np.zeros(3)
    e2 = np.zeros(3)
    m = np.zeros(3)
    n0 = n.copy()
    _frame(n0, e1, e2)
    u0 = u1 = 0.0
    f, g0, g1 = _chart_grad(mode, A, B, n0, e1, e2, 0.0, 0.0, m, xa, xb, g)
    gn = math.sqrt(g0 * g0 + g1 * g1)
    sc = 0.1 / max(gn, 1e-12)
    h00, h01, h11 = sc, 0.0, sc  # inverse Hessian of -f
    for _ in range(n_iter):
        if gn < 1e-13:
            break
        p0 = h00 * g0 + h01 * g1  # ascent direction
        p1 = h01 * g0 + h11 * g1
        slope = p0 * g0 + p1 * g1
        if slope <= 0.0:
            h00, h01, h11 = sc, 0.0, sc
            p0, p1, slope = sc * g0, sc * g1, sc * gn * gn
        t = 1.0
        ok = False
        for _ls in range(40):
            fn, q0, q1 = _chart_grad(mode, A, B, n0, e1, e2, u0 + t * p0, u1 + t * p1, m, xa, xb, g)
            if fn >= f + 1e-4 * t * slope:
                ok = True
                break
            t *= 0.5
        if not ok:
            break
        s0, s1 = t * p0, t * p1
        y0, y1 = -(q0 - g0), -(q1 - g1)  # gradient change of -f
        u0, u1, f, g0, g1 = u0 + s0, u1 + s1, fn, q0, q1
        gn = math.sqrt(g0 * g0 + g1 * g1)
        sy = s0 * y0 + s1 * y1
        if sy > 1e-300:
            # BFGS update of the inverse Hessian H <- (I - r s y^T) H (I - r y s^T) + r s s^T
            r = 1.0 / sy
            hy0 = h00 * y0 + h01 * y1
            hy1 = h01 * y0 + h11 * y1
            yhy = y0 * hy0 + y1 * hy1
            h00 += (1.0 + r * yhy) * r * s0 * s0 - r * (hy0 * s0 + s0 * hy0)
            h01 += (1.0 + r * yhy) * r * s0 * s1 - r * (hy0 * s1 + s0 * hy1)
            h11 += (1.0 + r * yhy) * r * s1 * s1 - r * (hy1 * s1 + s1 * hy1)
        if abs(s0) + abs(s1) < 1e-14:
            break
        if u0 * u0 + u1 * u1 > 0.09:  # re-centre the chart
            n0[:] = m
            _frame(n0, e1, e2)
            u0 = u1 = 0.0
            f, g0, g1 = _chart_grad(mode, A, B, n0, e1, e2, 0.0, 0.0, m, xa, xb, g)
            gn = math.sqrt(g0 * g0 + g1 * g1)
            h00, h01, h11 = sc, 0.0, sc
    _chart(n0, e1, e2, u0, u1, n)
    f = _objective(mode, A, B, n[0], n[1], n[2], xa, xb, g)
    return f


@njit(cache=True)
def _compass(mode, A, B, n, f):
    """Compass search around n (in place) from 1e-4 to 1e-9 rad; returns f.

    Robust where box-like shapes make f nearly non-smooth and BFGS stops
    early. Gains below 1e-15 m do not count and moves are capped, so a
    rounding-level plateau cannot keep it walking."""
    xa = np.zeros(3)
    xb = np.zeros(3)
    g = np.zeros(3)
    e1 = np.zeros(3)
    e2 = np.zeros(3)
    m = np.zeros(3)
    h = 1e-4
    moves = 0
    while h > 1e-9 and moves < 400:
        moves += 1
        moved = False
        _frame(n, e1, e2)
        for k in range(4):
            du = h if k == 0 else (-h if k == 1 else 0.0)
            dv = h if k == 2 else (-h if k == 3 else 0.0)
            _chart(n, e1, e2, du, dv, m)
            fm = _objective(mode, A, B, m[0], m[1], m[2], xa, xb, g)
            if fm > f + 1e-15:
                n[:] = m
                f = fm
                moved = True
                break
        if not moved:
            h *= 0.5
    return f


@njit(cache=True)
def maximise(mode, A, B, starts, n_starts, out):
    """Max of the dual objective over the sphere: best of ``starts`` (k, 3),
    local search from the ``n_starts`` best; writes ``out[0]`` f, ``out[2:5]`` n."""
    k = starts.shape[0]
    fs = np.empty(k)
    xa = np.zeros(3)
    xb = np.zeros(3)
    g = np.zeros(3)
    for i in range(k):
        fs[i] = _objective(mode, A, B, starts[i, 0], starts[i, 1], starts[i, 2], xa, xb, g)
    order = np.argsort(-fs)
    best_f = -1e300
    best_n = np.zeros(3)
    n = np.zeros(3)
    for j in range(min(n_starts, k)):
        i = order[j]
        n[:] = starts[i]
        f = _local_max(mode, A, B, n, fs[i], 200)
        if f > best_f:
            best_f = f
            best_n[:] = n
    if fs[order[0]] > best_f:
        best_f = fs[order[0]]
        best_n[:] = starts[order[0]]
    best_f = _compass(mode, A, B, best_n, best_f)
    out[0] = best_f
    out[2:5] = best_n
    _objective(mode, A, B, best_n[0], best_n[1], best_n[2], xa, xb, g)
    out[5:8] = xa
    out[8:11] = xb
    out[1] = math.sqrt((xb[0] - xa[0]) ** 2 + (xb[1] - xa[1]) ** 2 + (xb[2] - xa[2]) ** 2)
    return best_f


@njit(cache=True)
def sd_kernel(A, B, d0, starts, n_starts, tol, max_iter, out):
    """Signed distance A to B: GJK when separated, else the dual maximised.
    ``out[11]`` = 1 when separated."""
    if gjk(A, B, d0, tol, max_iter, out):
        out[11] = 1.0
        return
    maximise(0, A, B, starts, n_starts, out)
    if out[0] > 0.0:
        out[0] = 0.0
    out[11] = 0.0


@njit(cache=True)
def sd_batch(As, Bs, d0s, starts, n_starts, tol, max_iter, outs):
    """:func:`sd_kernel` over rows (k, 17), (k, 17), (k, 3) into outs (k, 12)."""
    for i in range(As.shape[0]):
        sd_kernel(As[i], Bs[i], d0s[i], starts, n_starts, tol, max_iter, outs[i])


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
