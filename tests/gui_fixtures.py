"""Shared pieces of the GUI tests: a hand-made map with the HapMap interface, pixel helpers."""

from __future__ import annotations

import contextlib
import io

import numpy as np

from lfdia_drake.guidance.voxels import forward_axis


class FixedSource:
    """A pose source whose device pose the test sets (``p``, ``q`` attributes); fixed objects and gripper."""

    def __init__(self, p, q, *, objects=None, gripper=None):
        self.p, self.q = np.asarray(p, float), np.asarray(q, float)
        self._objects, self._gripper = dict(objects or {}), gripper

    def pose(self, t):
        return self.p, self.q

    def objects(self, t):
        return dict(self._objects)

    def gripper(self, t):
        return self._gripper


class HandMap:
    """HapMap-like map on a scenario's task space with a given status per pose.

    ``set_dynamic_object`` marks every pose within the object's bounding
    sphere (plus ``margin``) as collision (status 2): a closed-form stand-in
    for the map's dynamic update, enough to see the redraw happen.
    """

    def __init__(self, task_space, status_of):
        P, Q = task_space.positions(), task_space.quaternions()
        self.positions = np.repeat(P, len(Q), axis=0)
        self.quaternions = np.tile(Q, (len(P), 1))
        self.forward_axes = forward_axis(self.quaternions)
        self._base = np.asarray(status_of(self.positions, self.forward_axes), dtype=np.int8)
        self.status = self._base.copy()
        self.objects = {}

    def set_dynamic_object(self, obj, margin: float = 0.05):
        before = self.status.copy()
        self.objects[obj.name] = obj
        self.status = self._base.copy()
        for o in self.objects.values():
            r = 0.5 * np.linalg.norm(o.size) + margin
            self.status[np.linalg.norm(self.positions - np.asarray(o.position), axis=1) <= r] = 2
        return np.flatnonzero(self.status != before)


def png_to_array(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


def is_red(rgb) -> np.ndarray:
    rgb = np.asarray(rgb)
    return (rgb[..., 0] > 150) & (rgb[..., 0] > rgb[..., 1] + 60) & (rgb[..., 0] > rgb[..., 2] + 60)


def is_reddish(rgb) -> np.ndarray:
    """Red voxels drawn faded over grey: red clearly above green and blue, green close to blue (not orange)."""
    rgb = np.asarray(rgb)
    return ((rgb[..., 0] > rgb[..., 1] + 25) & (rgb[..., 0] > rgb[..., 2] + 25)
            & (np.abs(rgb[..., 1] - rgb[..., 2]) < 40))


def is_blue(rgb) -> np.ndarray:
    rgb = np.asarray(rgb)
    return (rgb[..., 2] > 120) & (rgb[..., 2] > rgb[..., 0] + 60)


PROJECT_JS = """
(() => {
  const m = viewer.scene_tree.find(['guidance']).object.matrixWorld.elements;
  const v = viewer.camera.matrixWorldInverse.elements;
  const p = viewer.camera.projectionMatrix.elements;
  const r = viewer.renderer.domElement.getBoundingClientRect();
  return {m: Array.from(m), v: Array.from(v), p: Array.from(p), w: r.width, h: r.height};
})()
"""


def project(page, points_W) -> np.ndarray:
    """Pixel (column, row) of W points in the page's Meshcat view."""
    cam = page.evaluate(PROJECT_JS)
    M, V, P = (np.array(cam[k]).reshape(4, 4).T for k in ("m", "v", "p"))  # three.js is column-major
    x = np.column_stack([np.asarray(points_W, float), np.ones(len(points_W))])
    clip = (P @ V @ M @ x.T).T
    ndc = clip[:, :3] / clip[:, 3:4]
    return np.column_stack([(ndc[:, 0] + 1) * 0.5 * cam["w"], (1 - ndc[:, 1]) * 0.5 * cam["h"]])


def fraction_with(mask, pixels, radius: int = 3) -> float:
    """Fraction of pixel positions with a masked pixel within ``radius``."""
    h, w = mask.shape
    hits = 0
    for c, r in np.round(pixels).astype(int):
        if 0 <= r < h and 0 <= c < w:
            hits += bool(mask[max(r - radius, 0):r + radius + 1, max(c - radius, 0):c + radius + 1].any())
    return hits / max(len(pixels), 1)


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port free on a loopback address now (for a server in a test), so that
    tests, and test runs side by side on one machine, do not collide on fixed ports."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def guarded_meshcat(host: str):
    """Meshcat and the GUI's front on loopback address ``host`` (ports of their own), as ``lfdia gui`` runs them.

    Yields ``(meshcat, front, controls)``: the app gets ``controls`` (its
    clicks and slider values come from the front); a page opens ``front.url``.
    """
    from pydrake.geometry import Meshcat, MeshcatParams

    from lfdia_drake.apps.gui.front import GuardedControls, GuiFront

    meshcat = Meshcat(MeshcatParams(host=host, port=free_port(host)))
    with GuiFront(meshcat.web_url(), host=host, port=free_port(host)) as front:
        yield meshcat, front, GuardedControls(meshcat, front.records)


class HandDirectionMap:
    """MultiDirectionMap-like map of a scenario's ``task_spaces`` with hand-made free branches.

    Every pose gets its true closed-form IK branches (``kinematics.ik``) and
    their ids; ``free_of(k, positions, forward_axes, ids) -> (N, 8) bool``
    says which are free in direction k (only existing branches count).
    R* of a direction: the poses free on branch ``r_star_branch_id``.
    """

    def __init__(self, scenario, kinematics, free_of, *, r_star_branch_id: int = 6):
        from lfdia_drake.hap.map import CONFIGURATION_CHANGE, REPRODUCIBLE, UNREACHABLE
        from lfdia_drake.hap.task_space import task_space_from
        from lfdia_drake.robot.kinematics import configuration_branch
        from lfdia_drake.robot.scenario import nominal_direction

        spaces = scenario.task_spaces
        self.names = [ts.name for ts in spaces]
        self.directions = np.array([nominal_direction(ts) for ts in spaces])
        parts = [task_space_from(ts) for ts in spaces]
        sizes = [len(p) for p in parts]
        self.offsets = np.concatenate([[0], np.cumsum(sizes)])
        self.direction_of_pose = np.repeat(np.arange(len(parts)), sizes)
        self.positions = np.concatenate([p.positions for p in parts])
        self.quaternions = np.concatenate([p.quaternions for p in parts])
        self.forward_axes = forward_axis(self.quaternions)
        X = np.concatenate([p.transforms() for p in parts])
        self.branches = np.full((len(X), 8, 6), np.nan)
        for i, x in enumerate(X):
            Q = kinematics.ik(x, parts[0].frame)
            self.branches[i, :len(Q)] = Q
        self.n_ik = np.isfinite(self.branches[..., 0]).sum(axis=1)
        self.branch_ids = configuration_branch(self.branches)
        self.free = np.zeros((len(X), 8), dtype=bool)
        for k in range(len(parts)):
            s = self.direction_poses(k)
            self.free[s] = free_of(k, self.positions[s], self.forward_axes[s], self.branch_ids[s])
        self.free &= self.branch_ids >= 0
        on = self.free & (self.branch_ids == r_star_branch_id)
        self.in_r_star = on.any(axis=1)
        self.r_star_branch = np.where(self.in_r_star, np.argmax(on, axis=1), -1)
        self.status = np.where(self.in_r_star, REPRODUCIBLE, CONFIGURATION_CHANGE).astype(np.int8)
        self.status[self.n_ik == 0] = UNREACHABLE

    def __len__(self):
        return len(self.positions)

    def direction_poses(self, k):
        return slice(int(self.offsets[k]), int(self.offsets[k + 1]))

    def set_dynamic_object(self, obj):
        return np.empty(0, dtype=np.int64)
