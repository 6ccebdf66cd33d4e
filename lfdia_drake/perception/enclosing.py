"""Primitives (box, cylinder, capsule, sphere) that contain fitted superquadrics.

A scenario's dynamic objects are Drake primitives (the HAP map's run-time
collision checks and the GUI's view take them as they are), so a fitted
superquadric takes the place of one as the smallest primitive of the same
kind, in the superquadric's frame, that contains it: the inflation that
made the fit contain the points carries over, nothing is shaved off.

The superquadric ``F(x, y, z) <= 1`` with
``F = (|x/a|^(2/e2) + |y/b|^(2/e2))^(e2/e1) + |z/c|^(2/e1)`` grows in every
``|coordinate|``, so (i) it lies in its box ``|x| <= a, |y| <= b,
|z| <= c``, and (ii) its projection along an axis is its section through
the centre across that axis: a superellipse with exponent ``e2`` (radii a, b)
across z, ``e1`` (radii b, c or a, c) across x or y. A cylinder along that
axis therefore needs the section's largest distance from the centre as its
radius and the superquadric's extent along the axis as its length.
"""

from __future__ import annotations

import numpy as np

from lfdia_drake.common.rotations import from_rotation_matrix, to_rotation_matrix

#: Kinds of :class:`~lfdia_drake.robot.scenario.DynamicObject` this module encloses with.
KINDS = ("box", "cylinder", "capsule", "sphere")


def superellipse_radius(r1: float, r2: float, eps: float, samples: int = 4097) -> float:
    """Largest distance (m) from the centre of ``|u/r1|^(2/eps) + |v/r2|^(2/eps) <= 1``.

    Closed form for a circle-like section (``r1 = r2``): ``r1 2^((1 - eps)/2)``
    for eps < 1 (the corner at 45 deg), ``r1`` for eps >= 1. Otherwise the
    maximum over the boundary ``(r1 cos^eps t, r2 sin^eps t)``, sampled and
    taken 1e-5 larger (the samples reach it to about 1e-7).
    """
    if np.isclose(r1, r2, rtol=1e-12, atol=0.0):
        return float(r1 * 2.0 ** (0.5 * (1.0 - eps))) if eps < 1.0 else float(r1)
    t = np.linspace(0.0, 0.5 * np.pi, samples)
    u, v = r1 * np.cos(t) ** eps, r2 * np.sin(t) ** eps
    return float(np.sqrt(u * u + v * v).max() * (1.0 + 1e-5))


def superquadric_radius(radii, eps, samples: int = 401) -> float:
    """Largest distance (m) from the centre of a superquadric: the maximum over its surface
    ``(a cos^e1 n cos^e2 w, b cos^e1 n sin^e2 w, c sin^e1 n)``, one octant sampled, taken 1e-4 larger
    (a smooth maximum: the samples reach it to about 1e-5)."""
    a, b, c = (float(v) for v in radii)
    e1, e2 = (float(v) for v in eps)
    n = np.linspace(0.0, 0.5 * np.pi, samples)[:, None]
    w = np.linspace(0.0, 0.5 * np.pi, samples)[None, :]
    x = a * np.cos(n) ** e1 * np.cos(w) ** e2
    y = b * np.cos(n) ** e1 * np.sin(w) ** e2
    z = np.broadcast_to(c * np.sin(n) ** e1, x.shape)
    return float(np.sqrt(x * x + y * y + z * z).max() * (1.0 + 1e-4))


def enclosing_primitive(kind: str, radii, eps, p_WS, q_WS) -> tuple:
    """``(size, position, quaternion)`` of the smallest ``kind`` in the superquadric's frame containing it.

    ``size`` follows :class:`~lfdia_drake.robot.scenario.DynamicObject`: a
    box's full lengths, a cylinder's or capsule's (radius, length along its
    z), a sphere's radius, all m; ``quaternion`` (w, x, y, z). A cylinder or
    capsule takes the axis of the three that gives the least volume, and the
    frame is turned (axes cycled) so that this axis is its z; a capsule of a
    cylinder's radius and length holds that cylinder.
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}; got {kind!r}")
    radii = np.asarray(radii, float)
    e1, e2 = (float(v) for v in eps)
    p = [float(v) for v in p_WS]
    if kind == "box":
        return [float(v) for v in 2.0 * radii], p, [float(v) for v in q_WS]
    if kind == "sphere":
        return [superquadric_radius(radii, (e1, e2))], p, [float(v) for v in q_WS]
    a, b, c = radii
    # (section radius, half length) along z, x, y: the sections across x and y have the exponent e1
    options = {2: (superellipse_radius(a, b, e2), c), 0: (superellipse_radius(b, c, e1), a),
               1: (superellipse_radius(a, c, e1), b)}
    axis = min(options, key=lambda k: options[k][0] ** 2 * options[k][1])
    r, half = options[axis]
    R = to_rotation_matrix(np.asarray(q_WS, float))
    R = R[:, [(axis + 1) % 3, (axis + 2) % 3, axis]]  # a cyclic permutation: still right-handed
    return [float(r), float(2.0 * half)], p, [float(v) for v in from_rotation_matrix(R)]


def enclosing_union(kind: str, shapes, q_WO) -> tuple:
    """``(size, position, quaternion)`` of a ``kind`` in the orientation ``q_WO`` containing several
    superquadrics ``(radii, eps, p_WS, q_WS)`` (a split object's parts): it contains the corners of
    every part's box, which contain the parts (conservative, not the smallest)."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}; got {kind!r}")
    R_WO = to_rotation_matrix(np.asarray(q_WO, float))
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    corners = np.concatenate([np.asarray(p, float) + (signs * np.asarray(r, float)) @ to_rotation_matrix(
        np.asarray(q, float)).T for r, _, p, q in shapes])
    local = corners @ R_WO  # in the object's frame, about the world origin
    lo, hi = local.min(axis=0), local.max(axis=0)
    centre_O = 0.5 * (lo + hi)
    position = [float(v) for v in R_WO @ centre_O]
    q = [float(v) for v in q_WO]
    d = local - centre_O
    if kind == "box":
        return [float(v) for v in hi - lo], position, q
    if kind == "sphere":
        return [float(np.linalg.norm(d, axis=1).max())], position, q
    return [float(np.hypot(d[:, 0], d[:, 1]).max()), float(hi[2] - lo[2])], position, q
