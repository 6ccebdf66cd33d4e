"""Relocating the workpiece and assembly point with sliders (thesis Section 6.4, Fig. 6.7)."""

from __future__ import annotations

import math

import numpy as np

from lfdia_drake.common.rotations import from_axis_angle, to_rigid_transform
from lfdia_drake.guidance.poses import DOWN

COLOURS = {"workpiece": (0.2, 0.75, 0.3, 1.0), "assembly_point": (0.2, 0.4, 0.95, 1.0)}  # green, blue as in Fig. 6.7
SIZE_M = (0.06, 0.06, 0.04)
APPROACH_M = 0.05  # the guidance arrow hovers this far above the workpiece


class RelocationSliders:
    """Sliders x, y (m) and yaw (deg) per object, the objects drawn, and the placements read back.

    ``start`` maps object name to ``(xyz (3,), yaw_deg)`` as demonstrated.
    """

    def __init__(self, meshcat, start: dict):
        from pydrake.geometry import Box, Rgba

        self.meshcat, self.start = meshcat, {k: (np.asarray(v[0], float), float(v[1])) for k, v in start.items()}
        for name, (xyz, yaw) in self.start.items():
            meshcat.AddSlider(f"{name} x", xyz[0] - 0.5, xyz[0] + 0.5, 0.001, xyz[0])
            meshcat.AddSlider(f"{name} y", xyz[1] - 0.5, xyz[1] + 0.5, 0.001, xyz[1])
            meshcat.AddSlider(f"{name} yaw", -180.0, 180.0, 1.0, float(np.clip(yaw, -180, 180)))
            meshcat.SetObject(f"/guidance/relocation/{name}", Box(*SIZE_M), Rgba(*COLOURS.get(name, (0.7, 0.7, 0.2, 1))))

    def placements(self) -> dict:
        out = {}
        for name, (xyz, _) in self.start.items():
            out[name] = (np.array([self.meshcat.GetSliderValue(f"{name} x"), self.meshcat.GetSliderValue(f"{name} y"),
                                   xyz[2]]), self.meshcat.GetSliderValue(f"{name} yaw"))
        return out

    def update(self, view) -> tuple:
        """Move the drawn objects; returns the guidance pose (above the workpiece, pointing down)."""
        placed = self.placements()
        for name, (xyz, yaw) in placed.items():
            q = from_axis_angle([0.0, 0.0, 1.0], math.radians(yaw))
            self.meshcat.SetTransform(f"/guidance/relocation/{name}", to_rigid_transform(xyz + [0, 0, 0.5 * SIZE_M[2]], q))
        anchor = placed.get("workpiece", next(iter(placed.values()), (np.zeros(3), 0.0)))[0]
        return anchor + [0.0, 0.0, SIZE_M[2] + APPROACH_M], DOWN.copy()

    def close(self) -> None:
        for name in self.start:
            for axis in ("x", "y", "yaw"):
                self.meshcat.DeleteSlider(f"{name} {axis}")


#: Skills whose motion is done relative to each object (MTM skills of Chapter 4).
OBJECT_SKILLS = {"workpiece": ("grasp",), "assembly_point": ("position", "release")}


def object_motion(demo, task, name: str) -> tuple:
    """Device poses of the skills done on object ``name``, in the object's demonstrated frame O.

    Returns ``(p_OT (M, 3) m, q_OT (M, 4))``; empty when the task has no
    such skill.
    """
    from lfdia_drake.common import rotations as rot

    p_WO, q_WO = (np.asarray(v, float) for v in task.objects[name])
    R_OW = rot.to_rotation_matrix(q_WO).T
    keep = np.zeros(len(demo.t), dtype=bool)
    for s in task.skills:
        if s.name in OBJECT_SKILLS.get(name, ()):
            keep |= (demo.t >= s.t_start_s) & (demo.t <= s.t_end_s)
    dev = demo.bodies["device"]
    p_OT = (dev.positions[keep] - p_WO) @ R_OW.T
    q_OT = rot.multiply(np.broadcast_to(rot.conjugate(q_WO), (int(keep.sum()), 4)), dev.quaternions[keep])
    return p_OT, q_OT


def show_recommendations(meshcat, voxels, demo, task, *, similarity: float) -> dict:
    """Recommended placements of each object as dots on the bench; returns ``{name: [Placement]}``."""
    from pydrake.geometry import Rgba
    from pydrake.perception import PointCloud

    from lfdia_drake.guidance.placements import recommend_placements

    c = voxels.centres
    out = {}
    for name in ("workpiece", "assembly_point"):
        if name not in task.objects:
            continue
        p_OT, q_OT = object_motion(demo, task, name)
        if len(p_OT) == 0:
            continue
        z = float(task.objects[name][0][2])
        yaw0 = math.degrees(math.atan2(*_yaw_sin_cos(task.objects[name][1])))
        good = [r for r in recommend_placements(voxels, p_OT[::5], q_OT[::5], xy_lower=c.min(axis=0)[:2] - 0.1,
                                                xy_upper=c.max(axis=0)[:2] + 0.1, z=z, step=0.05,
                                                yaws_deg=[yaw0 + d for d in (-60, -30, 0, 30, 60)],
                                                similarity=similarity)
                if r.fraction_in_r_star == 1.0]
        out[name] = good
        cloud = PointCloud(len(good))
        if good:
            cloud.mutable_xyzs()[:] = np.array([r.position for r in good]).T
        r, g, b, _ = COLOURS[name]
        meshcat.SetObject(f"/guidance/recommended/{name}", cloud, 0.02, Rgba(r, g, b, 0.9))
    return out


def _yaw_sin_cos(q) -> tuple:
    w, x, y, z = q
    return 2 * (w * z + x * y), 1 - 2 * (y * y + z * z)
