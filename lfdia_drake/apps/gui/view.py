"""The guidance view of thesis Section 3.4 (Fig. 3.5) in Drake's Meshcat.

Static scene in monotone grey, dynamic objects in colour, the device as a
blue arrow (luminous red near an active voxel), the robot hidden, and the
red voxels of :func:`lfdia_drake.guidance.voxels.activate`.

Drawing is batched: the active voxels are two point clouds, all active
voxels in the faded colour and the near ones over them in the full colour,
each re-sent only when its set changes (the big one only when the
orientation or height changes the active set); the arrow is
two pre-built objects whose visibility is toggled, moved by one
``SetTransform`` per frame. A frame therefore costs at most five Meshcat
messages whatever the number of voxels.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from lfdia_drake.guidance.rendered import render_activation
from lfdia_drake.guidance.voxels import Activation, VoxelMap, VoxelRule
from lfdia_drake.common.rotations import to_rigid_transform

ROOT = "/guidance"
GREY = (0.62, 0.62, 0.62, 1.0)
DYNAMIC_COLOURS = ((0.95, 0.6, 0.1, 1.0), (0.2, 0.7, 0.3, 1.0), (0.2, 0.45, 0.9, 1.0), (0.7, 0.3, 0.8, 1.0))
BLUE = (0.1, 0.3, 1.0, 1.0)
LUMINOUS_RED = (1.0, 0.05, 0.05, 1.0)
VOXEL_NEAR = (0.9, 0.0, 0.0, 0.55)
VOXEL_FADED = (0.9, 0.0, 0.0, 0.22)
ARROW_LENGTH_M = 0.12


@dataclasses.dataclass
class FrameStats:
    """What one :meth:`GuidanceView.update` did."""

    seconds: float
    active: int
    clouds_sent: int
    alert: bool


def _rgba(c):
    from pydrake.geometry import Rgba

    return Rgba(*c)


def _cone(radius: float, z0: float, z1: float, n: int = 16):
    """Vertices (3, n+2) and faces (3, 2n) of a cone with its base at z0 and tip at z1."""
    a = 2 * np.pi * np.arange(n) / n
    v = np.column_stack([radius * np.cos(a), radius * np.sin(a), np.full(n, z0)])
    v = np.vstack([v, [0.0, 0.0, z1], [0.0, 0.0, z0]])
    k = np.arange(n)
    side = np.column_stack([k, (k + 1) % n, np.full(n, n)])
    base = np.column_stack([(k + 1) % n, k, np.full(n, n + 1)])
    return v.T, np.vstack([side, base]).T.astype(np.int32)


class GuidanceView:
    """Draws the guidance view and updates it per device pose.

    Parameters
    ----------
    meshcat : pydrake.geometry.Meshcat
    voxels : VoxelMap
        The map's poses as voxels.
    rule : VoxelRule
        Activation parameters.
    snap_fade : bool
        Measure the fade from the device's grid cell, so the point clouds
        are re-sent only when the device crosses a cell (default True).
    """

    def __init__(self, meshcat, voxels: VoxelMap, rule: VoxelRule = VoxelRule(), *, snap_fade: bool = True):
        self.meshcat, self.voxels, self.rule, self.snap_fade = meshcat, voxels, rule, snap_fade
        self.meshcat.SetProperty("/Grid", "visible", False)
        self.meshcat.SetProperty("/Axes", "visible", False)
        self._sent: dict[str, np.ndarray | None] = {"near": None, "active": None}
        self._alert: bool | None = None
        self.last: Activation | None = None
        self.last_pose: tuple | None = None
        self.panels: list = []
        self._draw_arrow("blue", BLUE)
        self._draw_arrow("red", LUMINOUS_RED)
        self.meshcat.SetProperty(f"{ROOT}/device/red", "visible", False)

    # -- static content ------------------------------------------------------
    def _draw_arrow(self, name: str, colour) -> None:
        """Arrow along the device's +z with its tip at the device origin."""
        from pydrake.geometry import Cylinder
        from pydrake.math import RigidTransform

        path = f"{ROOT}/device/{name}"
        shaft = 0.7 * ARROW_LENGTH_M
        self.meshcat.SetObject(f"{path}/shaft", Cylinder(0.006, shaft), _rgba(colour))
        self.meshcat.SetTransform(f"{path}/shaft", RigidTransform([0.0, 0.0, -ARROW_LENGTH_M + 0.5 * shaft]))
        v, f = _cone(0.015, -0.3 * ARROW_LENGTH_M, 0.0)
        self.meshcat.SetTriangleMesh(f"{path}/head", v, f, _rgba(colour))

    def draw_scene(self, scenario, scene=None) -> None:
        """Scene geometry in grey (robot hidden) and dynamic objects in colour.

        ``scene`` is a :class:`~lfdia_drake.apps.gui.scene.SceneModel` of
        ``scenario`` (built here if not given).
        """
        from lfdia_drake.apps.gui.scene import SceneModel

        scene = SceneModel(scenario) if scene is None else scene
        for path, shape, X_WG, is_robot in scene.geometries:
            group = "robot" if is_robot else "scene"
            self.meshcat.SetObject(f"{ROOT}/{group}/{path}", shape, _rgba(GREY))
            self.meshcat.SetTransform(f"{ROOT}/{group}/{path}", X_WG)
        self.meshcat.SetProperty(f"{ROOT}/robot", "visible", False)
        for k, obj in enumerate(scenario.dynamic_objects):
            self.draw_dynamic_object(obj, colour=DYNAMIC_COLOURS[k % len(DYNAMIC_COLOURS)])

    def draw_dynamic_object(self, obj, *, colour=DYNAMIC_COLOURS[0]) -> None:
        from lfdia_drake.robot.collision import make_shape

        path = f"{ROOT}/objects/{obj.name}"
        self.meshcat.SetObject(path, make_shape(obj), _rgba(colour))
        self.meshcat.SetTransform(path, to_rigid_transform(obj.position, obj.quaternion))
        self.meshcat.SetProperty(path, "visible", bool(obj.enabled))

    def move_dynamic_object(self, name: str, position, quaternion) -> None:
        self.meshcat.SetTransform(f"{ROOT}/objects/{name}", to_rigid_transform(position, quaternion))

    def set_robot_visible(self, visible: bool) -> None:
        self.meshcat.SetProperty(f"{ROOT}/robot", "visible", bool(visible))

    def look_at_task_space(self) -> None:
        """Camera in front of and above the task space, looking at its centre."""
        c = self.voxels.centres
        lo, hi = c.min(axis=0), c.max(axis=0)
        target = 0.5 * (lo + hi)
        extent = float(np.max(hi - lo)) + 0.2
        self.meshcat.SetCameraPose(target + extent * np.array([0.75, 0.9, 0.75]), target)

    def show_views(self, pngs) -> list:
        """Verification images (Chapter 6) as panels behind the task space, facing the camera.

        Returns ``(path, corners (4, 3) m)`` per panel (also kept in ``panels``).
        """
        from lfdia_drake.apps.gui.images import show_images

        c = self.voxels.centres
        lo, hi = c.min(axis=0), c.max(axis=0)
        facing = np.array([0.75, 0.9, 0.0]) / np.hypot(0.75, 0.9)  # towards look_at_task_space's camera
        along = np.array([-facing[1], facing[0], 0.0])  # the viewer's right-hand side
        centre = 0.5 * (lo + hi) - (0.5 * float(np.max(hi - lo)) + 0.25) * facing
        pngs = list(pngs)
        corner = centre - 0.45 * len(pngs) * along  # about centred: panels are about 0.9 m wide
        self.panels = show_images(self.meshcat, pngs, p_WL=[corner[0], corner[1], hi[2] + 0.05], facing=facing,
                                  height_m=0.4)
        return self.panels

    def show_paths(self, *, demonstrated, reproduced) -> None:
        """Demonstrated (blue) and reproduced (green) tool paths as lines (Fig. 6.9)."""
        from pydrake.geometry import Rgba

        self.meshcat.SetLine(f"{ROOT}/paths/demonstrated", np.asarray(demonstrated, float).T, 2.0, Rgba(0.1, 0.3, 1, 1))
        self.meshcat.SetLine(f"{ROOT}/paths/reproduced", np.asarray(reproduced, float).T, 2.0, Rgba(0.1, 0.7, 0.2, 1))

    # -- per frame -----------------------------------------------------------
    def set_voxels(self, voxels: VoxelMap) -> None:
        """New map status (dynamic update): the next update redraws."""
        self.voxels = voxels
        self._sent = {"near": None, "active": None}

    def update(self, p_WD, q_WD) -> FrameStats:
        """Move the arrow to the device pose and redraw what changed."""
        start = time.perf_counter()
        # the same rule as the headless view a simulated operator looks at (ch3-validation)
        a = render_activation(self.voxels, self.rule, p_WD, q_WD, snap_fade=self.snap_fade)
        # "active" (every active voxel, faint) changes only when the orientation or the height
        # changes the active set; "near" (drawn over it, stronger) is small, so moving the
        # device re-sends little.
        sent = self._send_cloud("active", a.active, VOXEL_FADED) + self._send_cloud("near", a.near, VOXEL_NEAR)
        self.meshcat.SetTransform(f"{ROOT}/device", to_rigid_transform(p_WD, q_WD))
        if a.alert != self._alert:
            self.meshcat.SetProperty(f"{ROOT}/device/blue", "visible", not a.alert)
            self.meshcat.SetProperty(f"{ROOT}/device/red", "visible", a.alert)
            self._alert = a.alert
        self.last = a
        self.last_pose = (np.asarray(p_WD, float), np.asarray(q_WD, float))
        return FrameStats(seconds=time.perf_counter() - start, active=int(a.near.size + a.faded.size),
                          clouds_sent=sent, alert=a.alert)

    def _send_cloud(self, name: str, idx: np.ndarray, colour) -> int:
        previous = self._sent[name]
        if previous is not None and np.array_equal(previous, idx):
            return 0
        from pydrake.perception import PointCloud

        cloud = PointCloud(len(idx))
        if len(idx):
            cloud.mutable_xyzs()[:] = self.voxels.centres[idx].T
        # point_size is in world units: a voxel edge, slightly shrunk so neighbours stay apart
        self.meshcat.SetObject(f"{ROOT}/voxels/{name}", cloud, 0.85 * self.voxels.size, _rgba(colour))
        self._sent[name] = idx
        return 1
