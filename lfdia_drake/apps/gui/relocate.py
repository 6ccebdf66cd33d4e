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
