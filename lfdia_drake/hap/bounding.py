"""Bounding spheres of the robot's collision geometry, for the dynamic-object broad phase.

Every robot collision geometry G gets a sphere that contains it: centre
p_LG fixed in the DH frame L of the link it moves with, radius r_G (m).
Its world centre at configurations Q is X_WL(Q) p_LG, computed for many
configurations at once from the DH chain (:func:`lfdia_drake.robot.kinematics.dh_link_frames`). A
configuration whose spheres all miss an object's bounding box cannot touch
the object, so only the others need an exact (SceneGraph) check.
"""

from __future__ import annotations

import math

import numpy as np

from lfdia_drake.common.errors import ModelError
from lfdia_drake.robot.kinematics import dh_link_frames
from lfdia_drake.common.rotations import to_rotation_matrix

#: Added to every radius (m): rounding and the checker's contact tolerance.
MARGIN_M = 1e-3


def covering_spheres(shape) -> tuple[np.ndarray, np.ndarray]:
    """Spheres that together contain the shape: centres (k, 3) in the shape frame and radii (k,), m.

    Long shapes (capsules, cylinders, boxes) are cut along their longest
    axis into pieces no longer than their width, each inside one sphere;
    a capsule adds one sphere per hemispherical cap.
    """
    name = type(shape).__name__
    if name == "Sphere":
        return np.zeros((1, 3)), np.array([shape.radius()])
    if name == "Ellipsoid":
        return np.zeros((1, 3)), np.array([max(shape.a(), shape.b(), shape.c())])
    if name in ("Cylinder", "Capsule"):
        r, length = shape.radius(), shape.length()
        half = np.array([r, r, 0.5 * length])
        centres, radii = _slab_spheres(half, cross=r)
        if name == "Capsule":
            caps = np.array([[0.0, 0.0, -0.5 * length], [0.0, 0.0, 0.5 * length]])
            centres, radii = np.vstack([centres, caps]), np.concatenate([radii, [r, r]])
        return centres, radii
    if name == "Box":
        half = 0.5 * np.array([shape.width(), shape.depth(), shape.height()])
        return _slab_spheres(half, cross=None)
    raise ModelError(f"no bounding spheres for robot collision shape {name}")


def _slab_spheres(half, *, cross):
    """Cut a box of half extents ``half`` (or a cylinder of radius ``cross`` about z) along its longest axis."""
    axis = int(np.argmax(half)) if cross is None else 2
    others = np.delete(half, axis)
    width = 2.0 * (cross if cross is not None else float(np.min(others)))
    n = max(1, int(math.ceil(2.0 * half[axis] / max(width, 1e-9))))
    piece = half[axis] / n  # half length of a piece
    section = cross if cross is not None else float(np.linalg.norm(others))
    radius = math.hypot(section, piece)
    centres = np.zeros((n, 3))
    centres[:, axis] = -half[axis] + piece * (2 * np.arange(n) + 1)
    return centres, np.full(n, radius)


class RobotSpheres:
    """Covering spheres of a CollisionModel's robot geometry.

    ``link`` (G,) DH frame index, ``p_LG`` (G, 3) m, ``radius`` (G,) m,
    ``names`` (G,) the geometry each sphere covers; ``X_WB`` the arm base
    in W (4, 4).
    """

    def __init__(self, model):
        plant, kin = model.plant, model.kinematics
        inspector = model.scene_graph.model_inspector()
        ctx = kin.context
        q_save = plant.GetPositions(ctx).copy()
        rng = np.random.default_rng(1)
        Qs = rng.uniform(-math.pi, math.pi, (2, 6))
        try:
            X_WB = kin.plant.CalcRelativeTransform(ctx, plant.world_frame(), kin.base).GetAsMatrix4()
            link, p_LG, radius, names = [], [], [], []
            X_BL = dh_link_frames(Qs)
            poses = []
            bodies = [plant.get_body(b) for i in model.robot_instances for b in plant.GetBodyIndices(i)]
            for q in Qs:
                kin.set_positions(q)
                poses.append({b.index(): plant.EvalBodyPoseInWorld(ctx, b).GetAsMatrix4() for b in bodies})
            for body in bodies:
                gids = plant.GetCollisionGeometriesForBody(body)
                if not gids:
                    continue
                # offsets[j][L] = X_L,Body at configuration j; the body moves with L if both agree
                offsets = [np.linalg.inv(X_WB @ X_BL[j]) @ poses[j][body.index()] for j in range(2)]
                match = [L for L in range(7) if np.allclose(offsets[0][L], offsets[1][L], atol=1e-9)]
                if not match:
                    raise ModelError(f"robot body '{body.name()}' does not move rigidly with a DH link")
                L = match[-1]
                X_LBody = offsets[0][L]
                for gid in gids:
                    X_LG = X_LBody @ inspector.GetPoseInFrame(gid).GetAsMatrix4()
                    centres, radii = covering_spheres(inspector.GetShape(gid))
                    for c, r in zip(centres, radii):
                        link.append(L)
                        p_LG.append(X_LG[:3, :3] @ c + X_LG[:3, 3])
                        radius.append(r + MARGIN_M)
                        names.append(inspector.GetName(gid))
        finally:
            plant.SetPositions(ctx, q_save)
        self.X_WB = X_WB
        self.link = np.array(link)
        self.p_LG = np.array(p_LG)
        self.radius = np.array(radius)
        self.names = names

    def centres(self, Q) -> np.ndarray:
        """World centres p_WG of every sphere at configurations Q (M, 6) -> (M, G, 3) m."""
        X = self.X_WB[None, None] @ dh_link_frames(Q)[:, self.link]  # (M, G, 4, 4)
        return np.einsum("mgij,gj->mgi", X[..., :3, :3], self.p_LG) + X[..., :3, 3]


def object_box(obj):
    """(p_WO (3,), R_WO (3, 3), half extents (3,)) of a dynamic object's bounding box (m)."""
    s = np.asarray(obj.size, dtype=float)
    if obj.shape == "box":
        h = 0.5 * s
    elif obj.shape == "cylinder":
        h = np.array([s[0], s[0], 0.5 * s[1]])
    elif obj.shape == "capsule":
        h = np.array([s[0], s[0], 0.5 * s[1] + s[0]])
    elif obj.shape == "sphere":
        h = np.full(3, s[0])
    else:
        raise ModelError(f"dynamic object '{obj.name}': no bounding box for shape '{obj.shape}'")
    q = np.asarray(obj.quaternion, dtype=float)
    return np.asarray(obj.position, dtype=float), to_rotation_matrix(q / np.linalg.norm(q)), h


def sphere_bounds(centres, radius) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounds (M, 3) lo, hi of the spheres of each row of centres (M, G, 3)."""
    r = radius[None, :, None]
    return np.min(centres - r, axis=1), np.max(centres + r, axis=1)


def spheres_touch_box(centres, radius, box, bounds=None) -> np.ndarray:
    """(M,) bool: any sphere of a row (centres (M, G, 3) m, radius (G,) m) meets the box.

    ``bounds`` (lo, hi) from :func:`sphere_bounds` skip the rows whose
    bounds miss the box's world-aligned bounds.
    """
    p, R, h = box
    out = np.zeros(len(centres), dtype=bool)
    rows = np.arange(len(centres))
    if bounds is not None:
        ext = np.abs(R) @ h
        lo, hi = bounds
        rows = np.flatnonzero(np.all((lo <= p + ext) & (hi >= p - ext), axis=1))
    if len(rows) == 0:
        return out
    c = centres[rows]
    dt = c.dtype
    local = (c - p.astype(dt)) @ R.astype(dt)  # R^T (c - p), row-vector form
    gap = np.maximum(np.abs(local) - h.astype(dt), 0)
    out[rows] = np.any(np.sum(gap * gap, axis=-1) <= (radius.astype(dt)) ** 2, axis=-1)
    return out
