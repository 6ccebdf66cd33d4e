"""Superquadric shapes of the UR5e's links, their poses and Jacobians (thesis 7.2.3).

The thesis' fields act on one end-effector superquadric (Chapter 5); its
outlook (7.2.3) extends them "to link collision". This module gives the
upper arm, the forearm and the wrist each one convex superquadric that
contains the link's collision geometry in ``models/ur5e/ur5e.urdf`` (read
from the file: cylinders and capsules), posed in the URDF link frame L:

``upper_arm``  ``ur5e::upper_arm_link``: the tube and the elbow (joint-3) module
``forearm``    ``ur5e::forearm_link``: the tube and the wrist-1 (joint-4) module
``wrist``      ``ur5e::wrist_1_link``: the stem and the wrist-2 (joint-5) module

Fit (:func:`fit_link_shape`): the collision primitives are sampled densely
on their surfaces; the superquadric is axis-aligned with L, centred on the
samples' bounding box, and for each (eps1, eps2) of a small grid its radii
are the box's half extents scaled by the largest gauge of the samples (the
gauge is homogeneous of degree 1, so the samples then lie inside) times
``1 + margin``; the grid point of least volume wins. The tests check the
containment against Drake's signed distance to the same geometry.

Kinematics without Drake (fast, at every control step): the link frames
from the DH frames of :func:`~lfdia_drake.robot.kinematics.dh_link_frames`
(``X_BL = X_B,DHk X_DHk,L``, k the link's last joint) and the geometric
Jacobians ``J`` (6 x 6) of a frame origin, rows ``[v (m/s); w (rad/s)]`` in
world, columns the joints: column j is ``[z_j x (p - o_j); z_j]`` for the
joints j that move the frame and 0 beyond (DH frame j-1's z axis ``z_j``
through its origin ``o_j``).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lfdia_drake.common.errors import InputError, ModelError
from lfdia_drake.fields.superquadric import GaugeParams, Superquadric, gauge
from lfdia_drake.robot.kinematics import DH_A, DH_ALPHA, DH_D

#: The links that get a shape: name -> (URDF link, DH frame index k of the link's last joint).
LINK_NAMES = ("upper_arm", "forearm", "wrist")
_LINKS = {"upper_arm": ("upper_arm_link", 2), "forearm": ("forearm_link", 3), "wrist": ("wrist_1_link", 4)}
#: Grid of roundness values tried by the fit (both eps1 and eps2).
EPS_GRID = (0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0)
DEFAULT_MARGIN = 0.01  # relative growth of the radii past the last sample (covers the sampling gaps)


def _urdf_path() -> Path:
    return Path(__file__).resolve().parents[1] / "models" / "ur5e" / "ur5e.urdf"


def _tx(x: float) -> np.ndarray:
    X = np.eye(4)
    X[0, 3] = x
    return X


def _rx_tz(alpha: float, d: float) -> np.ndarray:
    """``Rx(alpha) Tz(d)`` as a 4 x 4 matrix."""
    c, s = math.cos(alpha), math.sin(alpha)
    X = np.eye(4)
    X[1:3, 1:3] = [[c, -s], [s, c]]
    X[:3, 3] = X[:3, :3] @ np.array([0.0, 0.0, d])
    return X


#: X_DHk,L: URDF link frame L in DH frame k. DH frame k is L followed by the
#: DH step's constant part (Tx(a_k) for the upper arm and forearm; Tz(d_4)
#: Rx(alpha_4) for wrist 1), so L = DH_k times its inverse.
X_DH_L = {
    "upper_arm": _tx(-DH_A[1]),
    "forearm": _tx(-DH_A[2]),
    "wrist": _rx_tz(-DH_ALPHA[3], -DH_D[3]),
}


@dataclass(frozen=True)
class LinkShape:
    """A link's superquadric: ``name`` (one of :data:`LINK_NAMES`), ``shape``
    (pose ``X_LS`` in the URDF link frame L), ``k`` the DH index of the
    link's last joint, ``X_DH_L`` (4, 4), ``primitives`` the collision
    geometry it contains (dicts: kind, radius, length m, X_LG 4 x 4)."""

    name: str
    shape: Superquadric
    k: int
    X_DH_L: np.ndarray
    primitives: tuple


def _origin(el) -> np.ndarray:
    X = np.eye(4)
    o = el.find("origin") if el is not None else None
    if o is None:
        return X
    xyz = [float(v) for v in o.get("xyz", "0 0 0").split()]
    r, p, y = [float(v) for v in o.get("rpy", "0 0 0").split()]
    # URDF rpy: R = Rz(y) Ry(p) Rx(r)
    X[:3, :3] = _rpy(r, p, y)
    X[:3, 3] = xyz
    return X


def _rpy(r, p, y) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def collision_primitives(urdf_link: str, urdf=None) -> tuple:
    """The collision cylinders and capsules of ``urdf_link`` in the URDF (default the shipped UR5e)."""
    path = Path(urdf) if urdf is not None else _urdf_path()
    try:
        # Drake's URDF extensions (drake:...) use a prefix the file does not declare
        root = ET.fromstring(path.read_text(encoding="utf-8").replace("drake:", "drake_"))
    except (OSError, ET.ParseError) as exc:
        raise ModelError(f"{path}: {exc}") from None
    link = root.find(f"link[@name='{urdf_link}']")
    if link is None:
        raise ModelError(f"{path}: no link named {urdf_link!r}")
    out = []
    for col in link.findall("collision"):
        g = col.find("geometry")
        kinds = [c for c in g] if g is not None else []
        if len(kinds) != 1 or kinds[0].tag not in ("cylinder", "capsule"):
            raise ModelError(f"{path}: link {urdf_link!r} collision {col.get('name')!r}: only one cylinder or "
                             f"capsule is supported; got {[c.tag for c in kinds]}")
        c = kinds[0]
        out.append({"kind": c.tag, "radius": float(c.get("radius")), "length": float(c.get("length")),
                    "X_LG": _origin(col), "name": col.get("name")})
    if not out:
        raise ModelError(f"{path}: link {urdf_link!r} has no collision geometry")
    return tuple(out)


def sample_primitive(prim, n: int = 40) -> np.ndarray:
    """Surface points (m, 3) of a cylinder or capsule in the link frame (its axis is the geometry's z)."""
    r, h = prim["radius"], prim["length"]
    phi = np.linspace(0.0, 2 * math.pi, 2 * n, endpoint=False)
    ring = np.stack([r * np.cos(phi), r * np.sin(phi)], axis=1)
    pts = []
    for z in np.linspace(-h / 2, h / 2, n):
        pts.append(np.column_stack([ring, np.full(len(ring), z)]))
    if prim["kind"] == "cylinder":
        for rr in np.linspace(0.0, r, n // 2):
            for z in (-h / 2, h / 2):
                pts.append(np.column_stack([rr / r * ring, np.full(len(ring), z)]))
    else:  # hemispherical caps
        for th in np.linspace(0.0, math.pi / 2, n // 2):
            for sgn in (-1.0, 1.0):
                pts.append(np.column_stack([math.cos(th) * ring, np.full(len(ring), sgn * (h / 2 + r * math.sin(th)))]))
    P = np.vstack(pts)
    X = prim["X_LG"]
    return P @ X[:3, :3].T + X[:3, 3]


def _volume(radii, e1, e2) -> float:
    from scipy.special import beta

    a, b, c = radii
    return 2.0 * a * b * c * e1 * e2 * beta(e1 / 2 + 1, e1) * beta(e2 / 2, e2 / 2)


def fit_link_shape(points, *, name: str = "", margin: float = DEFAULT_MARGIN, eps_grid=EPS_GRID) -> Superquadric:
    """The least-volume axis-aligned superquadric of the grid that contains ``points`` (n, 3) m."""
    P = np.asarray(points, float)
    lo, hi = P.min(axis=0), P.max(axis=0)
    centre, half = 0.5 * (lo + hi), np.maximum(0.5 * (hi - lo), 1e-4)
    best = None
    for e1 in eps_grid:
        for e2 in eps_grid:
            rho = gauge(P - centre, GaugeParams(half, [e1, e2]))
            radii = half * float(rho.max()) * (1.0 + margin)
            v = _volume(radii, e1, e2)
            if best is None or v < best[0]:
                best = (v, radii, e1, e2)
    _, radii, e1, e2 = best
    return Superquadric.make(radii, [e1, e2], centre, name=name)


def ur5e_link_shapes(links=LINK_NAMES, *, margin: float = DEFAULT_MARGIN, urdf=None) -> list:
    """:class:`LinkShape` s of ``links`` fitted to the URDF's collision geometry."""
    out = []
    for name in links:
        if name not in _LINKS:
            raise InputError(f"link {name!r}: must be one of {list(LINK_NAMES)}")
        urdf_link, k = _LINKS[name]
        prims = collision_primitives(urdf_link, urdf)
        pts = np.vstack([sample_primitive(p) for p in prims])
        out.append(LinkShape(name, fit_link_shape(pts, name=name, margin=margin), k, X_DH_L[name], prims))
    return out


_CA, _SA = np.cos(DH_ALPHA), np.sin(DH_ALPHA)


class ArmFrames:
    """Link-frame poses and Jacobians of the UR5e at a configuration, from the DH table.

    Parameters
    ----------
    X_WB : (4, 4) the arm base's pose in world (the plant's ``ur5e::base_link`` in W).
    X_FT : (4, 4) the tool frame T (e.g. the TCP) in the flange F.
    """

    def __init__(self, X_WB=None, X_FT=None):
        self.X_WB = np.eye(4) if X_WB is None else np.asarray(X_WB, float)
        self.X_FT = np.eye(4) if X_FT is None else np.asarray(X_FT, float)

    def evaluate(self, q):
        """``(X_W_DH (7, 4, 4), axes (6, 3), origins (6, 3))`` in world at q (6,) rad.

        The DH product of :func:`~lfdia_drake.robot.kinematics.dh_link_frames`
        for one configuration (that function broadcasts over batches, which
        costs more than the product itself at one q; the tests compare both)."""
        q = np.asarray(q, float)
        if q.shape != (6,):
            raise InputError(f"q must have shape (6,) (rad); got {q.shape}")
        out = np.empty((7, 4, 4))
        X = out[0] = self.X_WB
        T = np.zeros((4, 4))
        T[3, 3] = 1.0
        for i in range(6):
            ct, st = math.cos(q[i]), math.sin(q[i])
            T[0] = (ct, -st * _CA[i], st * _SA[i], DH_A[i] * ct)
            T[1] = (st, ct * _CA[i], -ct * _SA[i], DH_A[i] * st)
            T[2] = (0.0, _SA[i], _CA[i], DH_D[i])
            X = out[i + 1] = X @ T
        return out, out[:6, :3, 2], out[:6, :3, 3]

    @staticmethod
    def jacobian(p_W, k: int, axes, origins) -> np.ndarray:
        """Geometric Jacobian (6, 6) of a point ``p_W`` moved by joints 1..k (columns > k are 0)."""
        J = np.zeros((6, 6))
        J[:3, :k] = np.cross(axes[:k], p_W - origins[:k]).T
        J[3:, :k] = axes[:k].T
        return J

    def tool(self, X_W_DH, axes, origins):
        """``(X_WT (4, 4), J_T (6, 6))`` of the tool frame."""
        X_WT = X_W_DH[6] @ self.X_FT
        return X_WT, self.jacobian(X_WT[:3, 3], 6, axes, origins)

    def link(self, ls: LinkShape, X_W_DH, axes, origins):
        """``(X_WL (4, 4), J_L (6, 6))`` of a link's URDF frame L."""
        X_WL = X_W_DH[ls.k] @ ls.X_DH_L
        return X_WL, self.jacobian(X_WL[:3, 3], ls.k, axes, origins)
