"""Distances between several moving superquadrics (the arm's links) and fixed obstacles, at once.

:class:`~lfdia_drake.fields.radial_distance.RadialDistances` and
:class:`~lfdia_drake.fields.exact_field.ExactDistances` serve one moving
shape (the end-effector). The link repulsion (thesis 7.2.3,
:mod:`lfdia_drake.robot.link_repulsion`) asks for every (link, obstacle)
pair at every control step; :class:`LinkPairDistances` answers all pairs in
one call: the radial rows (5.12) in one vectorised gauge evaluation, the
exact rows (certified lower bounds, the compiled GJK dual of
:mod:`lfdia_drake.fields.exact_distance_fast`) in one loop over the
compiled kernel with per-pair warm starts -- the same math as those
classes, with the moving shape's pose given per row.

Far pairs, exact mode: the moving shape lies in its box ``|x| <= a, |y| <=
b, |z| <= c`` and the obstacle in its bounding sphere (radius
``|radii_O|``), so their gap (box to sphere centre minus that radius) is a
certified lower bound too; when it exceeds ``far_m`` it is the pair's
distance (gradient as for GJK with ``n`` the unit vector from the box's
nearest point to the sphere's centre), so only the near pairs cost a GJK
query; the field there is ``far_m^-(eta+1)`` weak and the step at the
switch bounded (the bound is below the exact distance).

Gradients are with respect to each moving shape's *centre* pose: position
``p_WS`` (m) and a world rotation increment ``theta`` (rad) of ``R_WS``;
the caller chains them through the Jacobian of the centre point.
"""

from __future__ import annotations

import threading

import numpy as np

from lfdia_drake.common.errors import InputError
from lfdia_drake.fields.superquadric import GaugeParams, gauge

#: Bounding-sphere gap (m) beyond which an exact-mode pair takes that gap as its distance.
FAR_M = 0.15
_I1 = np.array([1, 2, 0])
_I2 = np.array([2, 0, 1])


def _cross(a, b):
    return a[..., _I1] * b[..., _I2] - a[..., _I2] * b[..., _I1]


def box_sphere_gaps(P, R, half, p_O, r_O):
    """Gaps (m, n) m between boxes (centres P (m, 3), rotations R (m, 3, 3), half extents ``half``
    (m, 3)) and spheres (centres ``p_O`` (n, 3), radii ``r_O`` (n,)), with ``u`` (m, n, 3) the unit
    vector from each box's nearest point to the sphere's centre and ``r`` that point minus the box centre."""
    w = p_O[None, :, :] - P[:, None, :]  # (m, n, 3) world
    local = np.einsum("aji,abj->abi", R, w)
    clamped = np.clip(local, -half[:, None, :], half[:, None, :])
    r = np.einsum("aij,abj->abi", R, clamped)
    v = w - r
    n = np.maximum(np.sqrt(np.einsum("abk,abk->ab", v, v)), 1e-12)
    return n - r_O[None, :], v / n[..., None], r


class _Warm(threading.local):
    def __init__(self, n_pairs):
        self.warm = [None] * n_pairs
        self.out = np.empty(12)


class LinkPairDistances:
    """Obstacle distances of ``m`` moving shapes against ``n`` fixed ones.

    Parameters
    ----------
    moving : sequence of m Superquadric (radii and roundness used; poses come per call).
    obstacles : sequence of n Superquadric (world poses).
    distance : "radial" (5.12) or "exact" (certified lower bounds).
    """

    def __init__(self, moving, obstacles, *, distance: str = "exact", far_m: float = FAR_M):
        self.moving, self.obstacles = list(moving), list(obstacles)
        if distance not in ("radial", "exact"):
            raise InputError(f"distance must be 'radial' or 'exact'; got {distance!r}")
        self.distance = distance
        self.far_m = float(far_m)
        self.half = np.array([s.radii for s in self.moving], float).reshape(-1, 3)  # the moving shapes' boxes
        self.r_O = np.array([float(np.linalg.norm(s.radii)) for s in self.obstacles])  # obstacles' spheres
        m, n = self.m, self.n = len(self.moving), len(self.obstacles)
        self.p_Wi = np.array([s.p_WS for s in self.obstacles], float).reshape(n, 3)
        self.R_Wi = np.array([s.R_WS for s in self.obstacles], float).reshape(n, 3, 3)
        if distance == "radial":
            rows = [(a, b) for a in range(m) for b in range(n)]
            radii = [self.moving[a].radii for a, _ in rows] + [self.obstacles[b].radii for _, b in rows]
            eps = [self.moving[a].eps for a, _ in rows] + [self.obstacles[b].eps for _, b in rows]
            self.params = GaugeParams(np.array(radii).reshape(-1, 3), np.array(eps).reshape(-1, 2)) if rows else None
            self._R_Wi_rows = np.tile(self.R_Wi, (m, 1, 1))
            self._p_Wi_rows = np.tile(self.p_Wi, (m, 1))
        else:
            from lfdia_drake.fields.exact_distance import FAST_SCAN, FAST_STARTS
            from lfdia_drake.fields.exact_distance_fast import fibonacci_cached, pack
            from lfdia_drake.fields.sphere_search import sd_kernel

            self._kernel, self._starts = sd_kernel, FAST_STARTS
            self._scan = fibonacci_cached(FAST_SCAN)
            self._tails = [pack(s)[12:] for s in self.moving]
            self._packed = [pack(s) for s in self.obstacles]
            self._state = _Warm(m * n)
            self.tails = np.ascontiguousarray(np.array(self._tails).reshape(m, 5))
            self.packed = np.ascontiguousarray(np.array(self._packed).reshape(n, 17))

    def evaluate(self, p_WS, R_WS, *, with_gradient: bool = True):
        """``d`` (m, n) m and, with gradients, ``dd/dp_WS`` and ``dd/dtheta`` (m, n, 3) for the moving
        shapes' centres ``p_WS`` (m, 3) m and rotations ``R_WS`` (m, 3, 3)."""
        if self.distance == "radial":
            return self._radial(np.asarray(p_WS, float), np.asarray(R_WS, float), with_gradient)
        return self._exact(np.asarray(p_WS, float), np.asarray(R_WS, float), with_gradient)

    def _radial(self, P, R, with_gradient):
        m, n = self.m, self.n
        k = m * n
        c = (P[:, None, :] - self.p_Wi[None, :, :]).reshape(k, 3)  # centre line, moving minus obstacle
        L = np.sqrt(np.einsum("ij,ij->i", c, c))
        L = np.maximum(L, 1e-9)
        R_rows = np.repeat(R, n, axis=0)  # (k, 3, 3) moving rotation per row
        x = np.empty((2 * k, 3))
        x[:k] = np.einsum("kji,kj->ki", R_rows, c)  # R_WS^T c
        x[k:] = np.einsum("kji,kj->ki", self._R_Wi_rows, c)
        if not with_gradient:
            rho = gauge(x, self.params)
            return (L * (1.0 - 1.0 / rho[:k] - 1.0 / rho[k:])).reshape(m, n)
        rho, g = gauge(x, self.params, with_gradient=True)
        inv = 1.0 / rho
        ksum = 1.0 - inv[:k] - inv[k:]
        d = L * ksum
        # as RadialDistances.evaluate with signs (+1, -1, -1): grad of -r = -(u/rho - L R g / rho^2)
        g *= (-inv * inv)[:, None]
        g_E = np.einsum("kij,kj->ki", R_rows, g[:k])
        g_sum = g_E + np.einsum("kij,kj->ki", self._R_Wi_rows, g[k:])
        Lc = L[:, None]
        gp = (ksum / L)[:, None] * c - Lc * g_sum
        gth = _cross(c, g_E) * Lc
        return d.reshape(m, n), gp.reshape(m, n, 3), gth.reshape(m, n, 3)

    def _exact(self, P, R, with_gradient):
        m, n = self.m, self.n
        d = np.empty((m, n))
        gp = np.empty((m, n, 3))
        gth = np.empty((m, n, 3))
        st = self._state
        out = st.out
        gap, u, r = box_sphere_gaps(P, R, self.half, self.p_Wi, self.r_O)
        far = gap > self.far_m
        d[far] = gap[far]
        gp[far] = -u[far]
        gth[far] = _cross(u[far], r[far])
        for a in range(m):
            if far[a].all():
                continue
            E = np.concatenate([P[a], R[a].reshape(9), self._tails[a]])
            for b in np.flatnonzero(~far[a]):
                j = a * n + b
                w = st.warm[j]
                if w is None:
                    w = self.p_Wi[b] - P[a]
                    w = w / max(float(np.linalg.norm(w)), 1e-300)
                self._kernel(E, self._packed[b], w, self._scan, self._starts, 1e-9, 200, out)
                nrm = out[2:5].copy()
                st.warm[j] = nrm
                d[a, b] = out[0]
                gp[a, b] = -nrm
                gth[a, b] = _cross(nrm, out[5:8] - P[a])
        if not with_gradient:
            return d
        return d, gp, gth
