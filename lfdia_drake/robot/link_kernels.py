"""Compiled per-step kernels of the link repulsion (:mod:`lfdia_drake.robot.link_repulsion`).

The NumPy path there (``joint_gradients``, ``tool_gradients``) states the
math; these kernels do the same per control step without NumPy's per-call
overhead, which dominates for 3 links x a few obstacles
(docs/benchmarks.md, "Link repulsion"):

- :func:`arm_frames`: DH frames (as :func:`~lfdia_drake.robot.kinematics.dh_link_frames`),
  the link shapes' centre poses, the tool position, the joint axes and origins;
- :func:`radial_pairs`: the radial distance (5.12) of every (link, obstacle)
  pair and its gradient in the link shape's centre pose, the gauge of
  :func:`lfdia_drake.fields.superquadric.gauge` for one point;
- :func:`couple`: ``dd/dq = J_S^T g``, ``dd/dx_T`` by the damped ``J_T^-T``,
  the e_q chart and the gated repulsion sum (5.20).

The tests compare them with the NumPy path.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from lfdia_drake.fields.sphere_search import sd_kernel

_TINY = 1e-300


@njit(cache=True)
def arm_frames(q, X_WB, X_DH_S, ks, dh_a, dh_d, ca, sa, X_FT, X_WS, axes, origins, p_T):
    """Fill ``X_WS`` (m, 4, 4), ``axes``/``origins`` (6, 3) and ``p_T`` (3,) at q (6,) rad."""
    frames = np.empty((7, 4, 4))
    frames[0] = X_WB
    T = np.zeros((4, 4))
    T[3, 3] = 1.0
    for i in range(6):
        ct, st = math.cos(q[i]), math.sin(q[i])
        T[0, 0], T[0, 1], T[0, 2], T[0, 3] = ct, -st * ca[i], st * sa[i], dh_a[i] * ct
        T[1, 0], T[1, 1], T[1, 2], T[1, 3] = st, ct * ca[i], -ct * sa[i], dh_a[i] * st
        T[2, 0], T[2, 1], T[2, 2], T[2, 3] = 0.0, sa[i], ca[i], dh_d[i]
        frames[i + 1] = frames[i] @ T
    for i in range(6):
        for r in range(3):
            axes[i, r] = frames[i, r, 2]
            origins[i, r] = frames[i, r, 3]
    for a in range(ks.shape[0]):
        X_WS[a] = frames[ks[a]] @ X_DH_S[a]
    X_T = frames[6] @ X_FT
    for r in range(3):
        p_T[r] = X_T[r, 3]


@njit(cache=True)
def _gauge(x0, x1, x2, ir, p1, p2, r21, h1, g):
    """rho of one point in its shape frame, gradient into g (3,) (superquadric.gauge, one row)."""
    a0, a1, a2 = abs(x0) * ir[0], abs(x1) * ir[1], abs(x2) * ir[2]
    n12 = max(a0, a1)
    m = max(max(n12, a2), _TINY)
    y0, y1, y2 = a0 / m, a1 / m, a2 / m
    n12 = max(n12 / m, _TINY)
    t0, t1 = y0 / n12, y1 / n12
    A0, A1, A2 = t0 ** p2, t1 ** p2, y2 ** p1
    S = max(A0 + A1, 1.0)
    G12 = n12 ** p1 * S ** r21
    FX = max(G12 + A2, 1.0)
    FXh = FX ** h1
    M0 = p1 * G12 / (n12 * S)
    k = h1 * FXh / FX
    g[0] = M0 * t0 ** (p2 - 1.0) * k * ir[0] * (1.0 if x0 > 0 else (-1.0 if x0 < 0 else 0.0))
    g[1] = M0 * t1 ** (p2 - 1.0) * k * ir[1] * (1.0 if x1 > 0 else (-1.0 if x1 < 0 else 0.0))
    g[2] = p1 * y2 ** (p1 - 1.0) * k * ir[2] * (1.0 if x2 > 0 else (-1.0 if x2 < 0 else 0.0))
    return m * FXh


@njit(cache=True)
def radial_pairs(X_WS, p_Wi, R_Wi, ir_S, e_S, ir_O, e_O, d, gp, gth):
    """Radial obstacle distances (m, n) and gradients (m, n, 3) in the centre pose of each link shape.

    ``ir_*`` (., 3) inverse radii, ``e_*`` (., 4) = (p1, p2, r21, h1) of the gauge."""
    gE = np.empty(3)
    gi = np.empty(3)
    for a in range(X_WS.shape[0]):
        R = X_WS[a, :3, :3]
        for b in range(p_Wi.shape[0]):
            c = X_WS[a, :3, 3] - p_Wi[b]
            L = max(math.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]), 1e-9)
            xE = np.zeros(3)
            xi = np.zeros(3)
            for r in range(3):
                for k in range(3):
                    xE[r] += R[k, r] * c[k]
                    xi[r] += R_Wi[b, k, r] * c[k]
            rE = _gauge(xE[0], xE[1], xE[2], ir_S[a], e_S[a, 0], e_S[a, 1], e_S[a, 2], e_S[a, 3], gE)
            ri = _gauge(xi[0], xi[1], xi[2], ir_O[b], e_O[b, 0], e_O[b, 1], e_O[b, 2], e_O[b, 3], gi)
            iE, ii = 1.0 / rE, 1.0 / ri
            ks = 1.0 - iE - ii
            d[a, b] = L * ks
            wE = np.zeros(3)
            wi = np.zeros(3)
            for r in range(3):
                for k in range(3):
                    wE[r] += R[r, k] * gE[k] * (-iE * iE)
                    wi[r] += R_Wi[b, r, k] * gi[k] * (-ii * ii)
            for r in range(3):
                gp[a, b, r] = ks / L * c[r] - L * (wE[r] + wi[r])
            gth[a, b, 0] = L * (c[1] * wE[2] - c[2] * wE[1])
            gth[a, b, 1] = L * (c[2] * wE[0] - c[0] * wE[2])
            gth[a, b, 2] = L * (c[0] * wE[1] - c[1] * wE[0])


@njit(cache=True)
def couple(d, gp, gth, X_WS, ks, axes, origins, p_T, mu2, J_eq, dy, lam, eta, iota, d_min, g_out, c_acc):
    """The gated link repulsion (module docstring of link_repulsion) into ``c_acc`` (6,); ``g_out``
    (m, n, 6) gets ``dd/dy``."""
    m, n = d.shape
    J_T = np.empty((6, 6))
    for j in range(6):
        r0 = p_T[0] - origins[j, 0]
        r1 = p_T[1] - origins[j, 1]
        r2 = p_T[2] - origins[j, 2]
        z = axes[j]
        J_T[0, j] = z[1] * r2 - z[2] * r1
        J_T[1, j] = z[2] * r0 - z[0] * r2
        J_T[2, j] = z[0] * r1 - z[1] * r0
        J_T[3, j], J_T[4, j], J_T[5, j] = z[0], z[1], z[2]
    A = J_T @ J_T.T
    for i in range(6):
        A[i, i] += mu2
    gq = np.zeros((6, m * n))
    for a in range(m):
        p = X_WS[a, :3, 3]
        for j in range(ks[a]):
            z = axes[j]
            r0, r1, r2 = p[0] - origins[j, 0], p[1] - origins[j, 1], p[2] - origins[j, 2]
            v0, v1, v2 = z[1] * r2 - z[2] * r1, z[2] * r0 - z[0] * r2, z[0] * r1 - z[1] * r0
            for b in range(n):
                gq[j, a * n + b] = (gp[a, b, 0] * v0 + gp[a, b, 1] * v1 + gp[a, b, 2] * v2
                                    + gth[a, b, 0] * z[0] + gth[a, b, 1] * z[1] + gth[a, b, 2] * z[2])
    gx = np.linalg.solve(A, J_T @ gq)  # (6, m n): the damped J_T^-T of each row
    speed = math.sqrt(dy @ dy)
    for i in range(6):
        c_acc[i] = 0.0
    for a in range(m):
        for b in range(n):
            col = a * n + b
            g = g_out[a, b]
            for i in range(3):
                g[i] = gx[i, col]
                g[3 + i] = -(gx[3, col] * J_eq[0, i] + gx[4, col] * J_eq[1, i] + gx[5, col] * J_eq[2, i])
            if speed <= 0.0:
                continue
            dot = g @ dy
            if dot >= 0.0:
                continue
            gn = max(math.sqrt(g @ g), _TINY)
            dr = max(d[a, b], d_min)
            if iota[b] == 1.0:
                mag = -dot / gn * eta[b] * dr ** (-(eta[b] + 1.0))
            else:
                mag = (-dot / (gn * speed)) ** iota[b] * eta[b] * speed * dr ** (-(eta[b] + 1.0))
            for i in range(6):
                c_acc[i] += mag * lam[b, i] * g[i]


@njit(cache=True)
def exact_pairs(X_WS, tails, packed, far_m, half, r_O, warm, has_warm, scan, n_starts, out, d, gp, gth):
    """Certified lower bounds (m, n) on the exact distances and their gradients (m, n, 3) in the centre pose
    (:class:`~lfdia_drake.fields.link_distances.LinkPairDistances`, exact mode, in one compiled loop):
    GJK's dual value for near pairs (warm-started from ``warm`` (m n, 3) when ``has_warm``), the
    box-to-bounding-sphere gap beyond ``far_m`` (link_distances.box_sphere_gaps)."""
    m, n = d.shape
    E = np.empty(17)
    for a in range(m):
        for r in range(3):
            E[r] = X_WS[a, r, 3]
            for k in range(3):
                E[3 + 3 * r + k] = X_WS[a, r, k]
        for r in range(5):
            E[12 + r] = tails[a, r]
        for b in range(n):
            c0 = E[0] - packed[b, 0]
            c1 = E[1] - packed[b, 1]
            c2 = E[2] - packed[b, 2]
            L = max(math.sqrt(c0 * c0 + c1 * c1 + c2 * c2), 1e-9)
            # box of the link shape to the obstacle's bounding sphere
            rr = np.zeros(3)
            for i in range(3):
                li = -(X_WS[a, 0, i] * c0 + X_WS[a, 1, i] * c1 + X_WS[a, 2, i] * c2)  # R^T (p_O - p_S)
                li = min(max(li, -half[a, i]), half[a, i])
                for k in range(3):
                    rr[k] += X_WS[a, k, i] * li
            v0, v1, v2 = -c0 - rr[0], -c1 - rr[1], -c2 - rr[2]
            nv = max(math.sqrt(v0 * v0 + v1 * v1 + v2 * v2), 1e-12)
            gap = nv - r_O[b]
            if gap > far_m:
                u0, u1, u2 = v0 / nv, v1 / nv, v2 / nv
                d[a, b] = gap
                gp[a, b, 0], gp[a, b, 1], gp[a, b, 2] = -u0, -u1, -u2
                gth[a, b, 0] = u1 * rr[2] - u2 * rr[1]
                gth[a, b, 1] = u2 * rr[0] - u0 * rr[2]
                gth[a, b, 2] = u0 * rr[1] - u1 * rr[0]
                continue
            j = a * n + b
            if has_warm[j]:
                w = warm[j].copy()
            else:
                w = np.array([-c0 / L, -c1 / L, -c2 / L])
            sd_kernel(E, packed[b], w, scan, n_starts, 1e-9, 200, out)
            for r in range(3):
                warm[j, r] = out[2 + r]
            has_warm[j] = True
            d[a, b] = out[0]
            n0, n1, n2 = out[2], out[3], out[4]
            r0, r1, r2 = out[5] - E[0], out[6] - E[1], out[7] - E[2]
            gp[a, b, 0], gp[a, b, 1], gp[a, b, 2] = -n0, -n1, -n2
            gth[a, b, 0] = n1 * r2 - n2 * r1
            gth[a, b, 1] = n2 * r0 - n0 * r2
            gth[a, b, 2] = n0 * r1 - n1 * r0
