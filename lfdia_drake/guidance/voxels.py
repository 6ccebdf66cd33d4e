"""Which red voxels the guidance view shows (thesis Section 3.4).

The HAP map holds task-space poses (position and tool orientation); those
outside R* are the non-reproducible ones. The view compacts the six-
dimensional set into three dimensions (Section 3.4):

- a pose is *activated* when its forward axis (tool z axis) is within a
  similarity threshold of the device's forward axis, measured by the dot
  product of the two unit axes;
- all layers above the device's current height are removed;
- voxels farther than a fade distance from the device are drawn fainter;
- the device's arrow turns luminous red when the device is near an active
  voxel.

Several poses share one position (one per task-space orientation); a voxel
is one position, active when any of its non-reproducible poses is
activated. Everything here is NumPy on arrays; nothing draws.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from lfdia_drake.common.errors import InputError
from lfdia_drake.common.rotations import z_axis as forward_axis  # noqa: F401  (the device's forward axis)
from lfdia_drake.hap.map import COLLISION as STATUS_COLLISION
from lfdia_drake.hap.map import CONFIGURATION_CHANGE as STATUS_CONFIGURATION_CHANGE
from lfdia_drake.hap.map import REPRODUCIBLE as STATUS_REPRODUCIBLE
from lfdia_drake.hap.map import UNREACHABLE as STATUS_UNREACHABLE
#: Why a voxel is red, in the words shown to the operator (Section 3.6.2 asked for them).
REASONS = {
    STATUS_UNREACHABLE: "out of reach of the robot in this orientation",
    STATUS_COLLISION: "the robot would collide with the scene here",
    STATUS_CONFIGURATION_CHANGE: "the robot would have to flip its arm (a large configuration change) to get here",
}


@dataclasses.dataclass(frozen=True)
class VoxelRule:
    """Parameters of the activation rule (Section 3.4).

    similarity : float
        Minimum dot product between the device's and a pose's forward axes
        (cosine of the largest angle, default cos 30 deg ~ 0.866; the
        thesis' 45 deg tilts then never share a voxel set with "down").
    fade_distance_m : float
        Active voxels whose box lies farther than this from the device, m,
        are drawn faded.
    alert_distance_m : float
        The arrow turns red when an active voxel's box is within this
        distance of the device, m.
    height_margin_m : float
        Voxels whose centre lies more than this above the device, m, are
        hidden (0: every layer above the device's height is removed).
    """

    similarity: float = 0.8660254037844387
    fade_distance_m: float = 0.25
    alert_distance_m: float = 0.03
    height_margin_m: float = 0.0

    def __post_init__(self):
        if not -1.0 <= self.similarity <= 1.0:
            raise InputError(f"VoxelRule.similarity = {self.similarity}: must be a cosine in [-1, 1]")
        for name in ("fade_distance_m", "alert_distance_m"):
            if not getattr(self, name) >= 0.0:
                raise InputError(f"VoxelRule.{name} = {getattr(self, name)}: must be >= 0 m")


@dataclasses.dataclass(frozen=True, eq=False)
class VoxelMap:
    """Task-space poses grouped into voxels.

    Attributes
    ----------
    centres : ndarray, shape (V, 3)
        Voxel centres (distinct pose positions), m, frame W.
    size : float
        Edge length of a voxel, m (the task space's grid step).
    voxel_of_pose : ndarray, shape (N,), int
        Index into ``centres`` of each pose.
    forward_axes : ndarray, shape (N, 3)
        Unit tool z axis of each pose, W.
    status : ndarray, shape (N,), int8
        HAP status of each pose (0 = in R*).
    """

    centres: np.ndarray
    size: float
    voxel_of_pose: np.ndarray
    forward_axes: np.ndarray
    status: np.ndarray

    @classmethod
    def from_poses(cls, positions, forward_axes, status, *, size: float) -> "VoxelMap":
        """Group poses by position; ``positions`` (N, 3) m, ``forward_axes`` (N, 3), ``status`` (N,)."""
        p = np.asarray(positions, dtype=float)
        z = np.asarray(forward_axes, dtype=float)
        s = np.asarray(status)
        if p.ndim != 2 or p.shape[1] != 3:
            raise InputError(f"positions: expected shape (N, 3), got {p.shape}")
        if z.shape != p.shape:
            raise InputError(f"forward_axes: expected shape {p.shape}, got {z.shape}")
        if s.shape != (len(p),):
            raise InputError(f"status: expected shape ({len(p)},), got {s.shape}")
        if not size > 0.0:
            raise InputError(f"size = {size}: the voxel edge must be > 0 m")
        norms = np.linalg.norm(z, axis=1)
        if np.any(np.abs(norms - 1.0) > 1e-6):
            bad = int(np.argmax(np.abs(norms - 1.0)))
            raise InputError(f"forward_axes[{bad}] has norm {norms[bad]:.6g}; forward axes must be unit vectors")
        # Positions on one grid differ by multiples of size: round to a tenth of it to group them.
        keys = np.round(p / (0.1 * size)).astype(np.int64)
        _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
        return cls(centres=p[first], size=float(size), voxel_of_pose=inverse.ravel().astype(np.int64),
                   forward_axes=z, status=s.astype(np.int8))

    def with_status(self, status) -> "VoxelMap":
        """The same voxels with new pose status (after a dynamic update)."""
        s = np.asarray(status).astype(np.int8)
        if s.shape != self.status.shape:
            raise InputError(f"status: expected shape {self.status.shape}, got {s.shape}")
        return dataclasses.replace(self, status=s)


@dataclasses.dataclass(frozen=True, eq=False)
class Activation:
    """Result of the activation rule for one device pose.

    near, faded : ndarray of int
        Indices (sorted) into ``VoxelMap.centres`` of the active voxels
        drawn normally and drawn faded.
    alert : bool
        The device is within ``alert_distance_m`` of an active voxel.
    inside : int
        Voxel containing the device (-1 if none is active there).
    reason : int
        HAP status explaining ``inside`` (0 if none).
    """

    near: np.ndarray
    faded: np.ndarray
    alert: bool
    inside: int
    reason: int

    @property
    def active(self) -> np.ndarray:
        """All active voxel indices, sorted."""
        return np.union1d(self.near, self.faded)

    def reason_text(self) -> str:
        """The reason in words, or '' when the device is in no red voxel."""
        return REASONS.get(self.reason, "")


def box_distance(points, centres, half_size: float) -> np.ndarray:
    """Euclidean distance (m) from each point to axis-aligned cubes.

    ``points`` (3,) or (V, 3) and ``centres`` (V, 3) in m; ``half_size``
    is half the cube edge, m. Zero inside a cube.
    """
    excess = np.maximum(np.abs(np.asarray(points, float) - np.asarray(centres, float)) - half_size, 0.0)
    return np.sqrt(np.sum(excess * excess, axis=-1))


def activate(voxels: VoxelMap, p_WD, z_WD, rule: VoxelRule = VoxelRule(), *, fade_origin=None) -> Activation:
    """Apply the activation rule of Section 3.4 to one device pose.

    Parameters
    ----------
    voxels : VoxelMap
        The map's poses grouped into voxels.
    p_WD : array_like, shape (3,)
        Device position, m, W.
    z_WD : array_like, shape (3,)
        Device forward axis (normalised here), W.
    rule : VoxelRule
        Threshold, fade and alert distances, height margin.
    fade_origin : array_like, shape (3,), optional
        Point the fade distance is measured from, m (default ``p_WD``). The
        view passes the device's grid cell (:func:`snap_to_grid`) so that
        the faded set changes only when the device crosses a cell.

    Returns
    -------
    Activation
        Active voxels split into near and faded; whether the arrow alerts;
        the voxel the device is in and why it is red.
    """
    p = np.asarray(p_WD, dtype=float).reshape(3)
    z = np.asarray(z_WD, dtype=float).reshape(3)
    n = np.linalg.norm(z)
    if not np.all(np.isfinite(p)) or not np.isfinite(n) or n < 1e-9:
        raise InputError(f"device pose: position {p} and forward axis {z} must be finite, axis non-zero")
    similarity = voxels.forward_axes @ (z / n)
    pose_on = (voxels.status != STATUS_REPRODUCIBLE) & (similarity >= rule.similarity)
    on = np.zeros(len(voxels.centres), dtype=bool)
    on[voxels.voxel_of_pose[pose_on]] = True
    on &= voxels.centres[:, 2] <= p[2] + rule.height_margin_m + 1e-12
    idx = np.flatnonzero(on)
    d = box_distance(p, voxels.centres[idx], 0.5 * voxels.size)
    d_fade = d if fade_origin is None else box_distance(np.asarray(fade_origin, float).reshape(3),
                                                         voxels.centres[idx], 0.5 * voxels.size)
    near = idx[d_fade <= rule.fade_distance_m]
    faded = idx[d_fade > rule.fade_distance_m]
    alert = bool(np.any(d <= rule.alert_distance_m))
    inside, reason = -1, STATUS_REPRODUCIBLE
    if np.any(d == 0.0):
        inside = int(idx[np.argmin(np.where(d == 0.0, np.linalg.norm(voxels.centres[idx] - p, axis=1), np.inf))])
        reason = _reason(voxels, inside, pose_on, similarity)
    return Activation(near=near, faded=faded, alert=alert, inside=inside, reason=reason)


def snap_to_grid(voxels: VoxelMap, p_WD) -> np.ndarray:
    """Centre of the grid cell (of the voxel lattice) containing ``p_WD``, m."""
    origin = voxels.centres[0]
    return origin + voxels.size * np.round((np.asarray(p_WD, float) - origin) / voxels.size)


def _reason(voxels: VoxelMap, voxel: int, pose_on, similarity) -> int:
    """Status of the most similar activated pose of ``voxel``."""
    poses = np.flatnonzero((voxels.voxel_of_pose == voxel) & pose_on)
    return int(voxels.status[poses[np.argmax(similarity[poses])]])
