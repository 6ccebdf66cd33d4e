"""Repulsion of the arm's links from the scene's obstacles, felt by the end-effector (thesis 7.2.3).

Each link shape L (:mod:`lfdia_drake.robot.link_shapes`) has, against each
obstacle i, a distance ``d_Li`` -- radial (5.12) or a certified lower bound
on the exact one (:mod:`lfdia_drake.fields.exact_field`), computed by the
end-effector's own distance models with L in the end-effector's place --
and its gradient ``g_L = [dd/dp_WS; dd/dtheta_L]`` with respect to the link
shape's centre pose (position, world rotation increment), all pairs in one
call (:class:`~lfdia_drake.fields.link_distances.LinkPairDistances`).

Mapping to the end-effector. The UR5e has 6 joints, so a tool pose fixes
the configuration on its branch (``q = q(x_T)``, no null space): a link
cannot be moved without moving the tool. Its distance is therefore a
function of the tool pose, and its gradient there follows from the chain
rule through the joints (the transpose-Jacobian route)::

    dd/dq   = J_L^T g_L                       (6,)  "joint torque" of the unit force
    dd/dx_T = J_T^-T dd/dq                    (6,)  the tool wrench that balances it

(``J_L``, ``J_T`` the geometric Jacobians of the link shape's centre and of the
tool frame T; ``x_T`` the tool pose as position and world rotation
increment). ``J_T^-T`` is taken damped, ``(J_T J_T^T + mu^2 I)^-1 J_T``
(equal to ``J_T^-T`` for ``mu = 0``), so near a wrist singularity the
correction stays bounded instead of exploding. This route, rather than
``J_T J_L^+``, keeps the link's field a potential of the tool pose:
the *same* repulsion (5.19, 5.20 with NOTES erratum 2) then acts on the
CDMP as for the end-effector, with the same gain semantics per obstacle
(``lam`` (6,) per CDMP dimension, ``iota``, ``eta``), the same direction
gate (only while the tool's motion brings the link closer,
``cos th < 0``), and the CDMP's own attractor takes the deviation back as
soon as the link no longer approaches::

    c_acc = sum_{L,i} lam_i (-cos th_Li)^iota_i eta_i |v| d_Li^-(eta_i+1) dd_Li/dy

in the CDMP's error coordinates ``y = [x - x_T, e_q]``
(:mod:`lfdia_drake.fields.potential_fields` for the rotational part and
the velocity ``v = dy/dt``). Distances at or below ``d_min`` are clamped as
there (the caller warns).
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np

from lfdia_drake.common.errors import InputError
from lfdia_drake.common.values import gain6
from lfdia_drake.fields.potential_fields import D_MIN_DEFAULT, DISTANCE_MODES, rotation_terms
from lfdia_drake.fields.link_distances import LinkPairDistances, _cross
from lfdia_drake.fields.superquadric import GaugeParams
from lfdia_drake.robot.kinematics import DH_A, DH_D
from lfdia_drake.robot.link_shapes import _CA, _SA, ArmFrames, LinkShape

DAMPING_DEFAULT = 1e-3  # mu of the damped J_T^-T (m-scale; the UR5e's J_T entries are ~0.1 to 1)


@dataclass
class LinkObstacle:
    """An obstacle the links keep away from: ``shape`` (Superquadric, world
    pose), its repulsive gains ``lam`` (6,), ``iota``, ``eta`` (as a
    :class:`~lfdia_drake.fields.potential_fields.FieldShape`)."""

    shape: object
    lam: np.ndarray
    iota: float = 1.0
    eta: float = 1.0

    def __post_init__(self):
        name = self.shape.name or "?"
        self.lam = gain6(self.lam, name=f"link obstacle '{name}' lam", positive=False)
        for key in ("iota", "eta"):
            v = float(getattr(self, key))
            if not math.isfinite(v) or v < 0.0 or (key == "eta" and v <= 0.0):
                raise InputError(f"link obstacle '{name}': {key} must be finite and {'> 0' if key == 'eta' else '>= 0'}; "
                                 f"got {v!r}")
            setattr(self, key, v)


class LinkResult:
    """One evaluation: ``c_acc`` (6,), ``distances`` (links, obstacles) m,
    ``gradients`` (links, obstacles, 6) ``dd/dy``, ``clamped`` ((link,
    obstacle) names at or below d_min)."""

    __slots__ = ("c_acc", "distances", "gradients", "clamped")

    def __init__(self, c_acc, distances, gradients, clamped=()):
        self.c_acc, self.distances, self.gradients, self.clamped = c_acc, distances, gradients, tuple(clamped)


class LinkRepulsion:
    """Link-obstacle distances, their tool-pose gradients and the CDMP coupling term.

    Parameters
    ----------
    links : sequence of LinkShape.
    obstacles : sequence of LinkObstacle.
    frames : ArmFrames (base pose in world, tool frame T in the flange).
    distance : "exact" (default: certified lower bounds, so a run whose
        link distances stay > 0 keeps the links' collision geometry clear)
        or "radial" (thesis 5.12).
    d_min : m, distances are clamped to at least this.
    damping : mu of the damped ``J_T^-T``.
    """

    def __init__(self, links, obstacles, frames: ArmFrames, *, distance: str = "exact",
                 d_min: float = D_MIN_DEFAULT, damping: float = DAMPING_DEFAULT):
        self.links, self.obstacles = list(links), list(obstacles)
        if distance not in DISTANCE_MODES:
            raise InputError(f"distance must be one of {DISTANCE_MODES}; got {distance!r}")
        if not (math.isfinite(d_min) and d_min > 0):
            raise InputError(f"d_min must be > 0 (m); got {d_min!r}")
        if not (math.isfinite(damping) and damping >= 0):
            raise InputError(f"damping must be >= 0; got {damping!r}")
        self.frames, self.distance, self.d_min, self.mu2 = frames, distance, float(d_min), float(damping) ** 2
        shapes = [o.shape for o in self.obstacles]
        self.link_names = [ls.name for ls in self.links]
        self.obstacle_names = [s.name for s in shapes]
        self.model = LinkPairDistances([ls.shape for ls in self.links], shapes, distance=distance)
        # shape centre in its DH frame k: X_DHk,S = X_DHk,L X_LS
        self._X_DH_S = np.array([ls.X_DH_L @ _as4(ls.shape) for ls in self.links]).reshape(-1, 4, 4)
        self._k = np.array([ls.k for ls in self.links], int)
        self._mask = (np.arange(6)[None, :] < self._k[:, None]).astype(float)  # joints moving each link
        self.lam = np.array([o.lam for o in self.obstacles]).reshape(-1, 6)
        self.iota = np.array([o.iota for o in self.obstacles])
        self.eta = np.array([o.eta for o in self.obstacles])
        self._eta1 = -(self.eta + 1.0)
        self._iota_one = bool(np.all(self.iota == 1.0))
        self._exact_state = _ExactWarm(len(self.links) * len(shapes))
        self._ir_S, self._e_S = _gauge_rows([ls.shape for ls in self.links])
        self._ir_O, self._e_O = _gauge_rows(shapes)

    @property
    def shape(self) -> tuple:
        return len(self.links), len(self.obstacles)

    def _centres(self, q):
        """World poses X_WS (links, 4, 4) of the link shapes and the frames' (X, axes, origins)."""
        X, axes, origins = self.frames.evaluate(q)
        X_WS = X[self._k] @ self._X_DH_S
        return X_WS, X, axes, origins

    def link_poses(self, q) -> list:
        """World poses X_WL (4, 4) of the link frames at q (6,) rad."""
        X, axes, origins = self.frames.evaluate(q)
        return [self.frames.link(ls, X, axes, origins)[0] for ls in self.links]

    def distances(self, q) -> np.ndarray:
        """Link-obstacle distances (links, obstacles) m at q (6,) rad."""
        X_WS = self._centres(q)[0]
        return self.model.evaluate(X_WS[:, :3, 3], X_WS[:, :3, :3], with_gradient=False)

    def joint_gradients(self, q):
        """``(d (links, obstacles) m, dd/dq (links, obstacles, 6) m/rad, J_T (6, 6))`` at q.

        ``dd/dq = J_S^T [dd/dp_WS; dd/dtheta]`` with ``J_S`` the Jacobian of the
        shape's centre (moved by the link's joints only)."""
        X_WS, X, axes, origins = self._centres(q)
        p_S = X_WS[:, :3, 3]
        d, gp, gth = self.model.evaluate(p_S, X_WS[:, :3, :3])
        X_WT = X[6] @ self.frames.X_FT
        pts = np.vstack([p_S, X_WT[None, :3, 3]])  # link centres, then the tool
        Jv = _cross(axes[None, :, :], pts[:, None, :] - origins[None, :, :])  # (links + 1, joints, 3)
        gq = (np.einsum("abx,ajx->abj", gp, Jv[:-1]) + gth @ axes.T) * self._mask[:, None, :]
        J_T = np.empty((6, 6))
        J_T[:3], J_T[3:] = Jv[-1].T, axes.T
        return d, gq, J_T

    def tool_gradients(self, q):
        """``(d, dd/dx_T (links, obstacles, 6))``: gradients with respect to the tool's
        position (m) and world rotation increment (rad), through the damped ``J_T^-T``."""
        d, gq, J_T = self.joint_gradients(q)
        A = J_T @ J_T.T
        A[np.diag_indices(6)] += self.mu2
        # J_T^-T gq_k = (J_T J_T^T + mu^2 I)^-1 J_T gq_k, all rows at once
        gx = np.linalg.solve(A, J_T @ gq.reshape(-1, 6).T).T
        return d, gx.reshape(gq.shape)

    def evaluate(self, q, e_q, dy) -> LinkResult:
        """Coupling term at configuration q (6,) rad, CDMP rotational state e_q (3,) rad and rate dy (6,).

        The compiled kernels of :mod:`lfdia_drake.robot.link_kernels` (the
        same math as :meth:`evaluate_numpy`, which the tests compare)."""
        from lfdia_drake.robot import link_kernels as lk

        q = np.asarray(q, float)
        dy = np.asarray(dy, float)
        nl, no = self.shape
        X_WS, axes, origins, p_T = np.empty((nl, 4, 4)), np.empty((6, 3)), np.empty((6, 3)), np.empty(3)
        lk.arm_frames(q, self.frames.X_WB, self._X_DH_S, self._k, DH_A, DH_D, _CA, _SA, self.frames.X_FT,
                      X_WS, axes, origins, p_T)
        if self.distance == "radial":
            d, gp, gth = np.empty((nl, no)), np.empty((nl, no, 3)), np.empty((nl, no, 3))
            lk.radial_pairs(X_WS, self.model.p_Wi, self.model.R_Wi, self._ir_S, self._e_S, self._ir_O, self._e_O,
                            d, gp, gth)
        else:
            d, gp, gth = np.empty((nl, no)), np.empty((nl, no, 3)), np.empty((nl, no, 3))
            st = self._exact_state
            lk.exact_pairs(X_WS, self.model.tails, self.model.packed, self.model.far_m, self.model.half, self.model.r_O,
                           st.warm, st.has_warm, self.model._scan, self.model._starts, st.out, d, gp, gth)
        g = np.empty((nl, no, 6))
        c_acc = np.empty(6)
        lk.couple(d, gp, gth, X_WS, self._k, axes, origins, p_T, self.mu2, rotation_terms(e_q)[1], dy,
                  self.lam, self.eta, self.iota, self.d_min, g, c_acc)
        clamped = ()
        if d.min() <= self.d_min:
            clamped = tuple((self.link_names[a], self.obstacle_names[b]) for a, b in np.argwhere(d <= self.d_min))
        return LinkResult(c_acc, d, g, clamped)

    def evaluate_numpy(self, q, e_q, dy) -> LinkResult:
        """:meth:`evaluate` by the NumPy path (reference for the compiled one)."""
        d, g = self.tool_gradients(q)
        J = rotation_terms(e_q)[1]
        g[..., 3:] = -(g[..., 3:] @ J)  # dd/de_q = -J_l(e_q) dd/dtheta (potential_fields.PotentialField.gradients)
        clamped = ()
        if d.min() <= self.d_min:
            clamped = tuple((self.link_names[a], self.obstacle_names[b]) for a, b in np.argwhere(d <= self.d_min))
        speed = math.sqrt(float(dy @ dy))
        c_acc = np.zeros(6)
        if speed > 0.0 and d.size:
            neg = -np.minimum(g @ dy, 0.0)  # (links, obstacles): -<grad d, v> where approaching
            if neg.any():
                dr = np.maximum(d, self.d_min)
                gn = np.maximum(np.sqrt(np.einsum("abk,abk->ab", g, g)), 1e-300)
                if self._iota_one:
                    mag = neg / gn * self.eta * dr ** self._eta1
                else:
                    mag = (neg / (gn * speed)) ** self.iota * (self.eta * speed) * dr ** self._eta1
                c_acc = np.einsum("lo,ok,lok->k", mag, self.lam, g)
        return LinkResult(c_acc, d, g, clamped)


class _ExactWarm(threading.local):
    """Per-thread warm starts of the compiled exact pairs (they change how fast GJK converges, not its answer)."""

    def __init__(self, n_pairs):
        self.warm = np.zeros((n_pairs, 3))
        self.has_warm = np.zeros(n_pairs, dtype=np.bool_)
        self.out = np.empty(12)


def _gauge_rows(shapes):
    """Inverse radii (n, 3) and gauge exponents (n, 4) = (p1, p2, r21, h1) for the compiled kernels."""
    if not shapes:
        return np.zeros((0, 3)), np.zeros((0, 4))
    P = GaugeParams(np.array([s.radii for s in shapes]), np.array([s.eps for s in shapes]))
    return np.ascontiguousarray(P.inv_radii), np.ascontiguousarray(np.stack([P.p1, P.p2, P.r21, P.h1], axis=1))


def _as4(shape) -> np.ndarray:
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = shape.R_WS, shape.p_WS
    return X


def link_repulsion_from_scenario(scenario, kinematics, gains, *, links=None, distance: str = "exact",
                                 tool_frame: str = "tcp", **kwargs) -> LinkRepulsion:
    """A :class:`LinkRepulsion` of a scenario's obstacle superquadrics named in ``gains``.

    ``gains``: mapping obstacle name -> dict (or object) with ``lam``,
    ``iota``, ``eta``. ``kinematics``: the scenario's RobotKinematics (for
    the base pose and the tool frame ``tool_frame``).
    """
    from lfdia_drake.common.errors import ScenarioError
    from lfdia_drake.fields.scene import scene_shapes
    from lfdia_drake.robot.link_shapes import LINK_NAMES, ur5e_link_shapes

    _, shapes = scene_shapes(scenario)
    obstacles = []
    for name, g in gains.items():
        if name not in shapes or shapes[name][1] != "obstacle":
            have = sorted(n for n, (_, r) in shapes.items() if r == "obstacle")
            raise ScenarioError(f"scenario '{scenario.name}': link gains for {name!r}, not an obstacle superquadric; "
                                f"have {have}")
        g = g if isinstance(g, dict) else vars(g)
        unknown = set(g) - {"lam", "iota", "eta"}
        if unknown:
            raise ScenarioError(f"link gains for {name!r}: unknown fields {sorted(unknown)} (lam, iota, eta)")
        obstacles.append(LinkObstacle(shapes[name][0], **g))
    X_WB = kinematics.plant.CalcRelativeTransform(kinematics.context, kinematics.plant.world_frame(),
                                                  kinematics.base).GetAsMatrix4()
    frames = ArmFrames(X_WB, kinematics.tool_transform(tool_frame).GetAsMatrix4())
    shapes_ = ur5e_link_shapes(LINK_NAMES if links is None else links)
    return LinkRepulsion(shapes_, obstacles, frames, distance=distance, **kwargs)


__all__ = ["LinkObstacle", "LinkRepulsion", "LinkResult", "LinkShape", "link_repulsion_from_scenario"]
