"""Vicon (C3D) demonstrations: marker trajectories to rigid-body poses (thesis 7.2.1).

A body is a cluster of at least three markers. Its frame B is defined by
its first three markers, the way a motion-capture rigid body is set up:
origin at the first marker M1, x axis towards M2, z axis normal to the
plane of M1, M2, M3 (``x × (M3 - M1)``), y completing the right-handed
frame. The cluster's shape in B is the median over every frame in which
all of its markers were seen. In each frame the pose ``X_WB`` is the
least-squares rigid fit (Kabsch, via SVD) of that shape to the markers
seen (>= 3), so a marker lost now and then costs no accuracy; frames
with fewer than three are a gap, bridged (position linearly, orientation
by slerp, ``visible = 0``) up to ``max_gap_s`` and refused beyond it with
the frame range named. Marker units come from ``POINT:UNITS`` (mm or m).
The gripper signal comes from an analog channel (mean per frame,
thresholded) or from C3D events that close and open it. C3D files are
read with the ``ezc3d`` package.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from lfdia_drake.common import rotations as rot
from lfdia_drake.common.errors import DemonstrationError
from lfdia_drake.demonstration.container import BodyTrajectory, Demonstration

UNITS_TO_M = {"mm": 1e-3, "m": 1.0, "cm": 1e-2}
MAX_FILE_BYTES = 2 * 1024**3


@dataclasses.dataclass(frozen=True)
class GripperSource:
    """Where the gripper state comes from: ``analog`` channel label with ``threshold`` (in the
    channel's units; above it = closed), or event labels ``close_event`` / ``open_event``."""

    analog: str | None = None
    threshold: float = 2.5
    close_event: str | None = None
    open_event: str | None = None


def _read(path):
    from lfdia_drake.common.inputs import check_input_file

    try:
        check_input_file(path, what="C3D file", limit=MAX_FILE_BYTES, error=DemonstrationError)
    except FileNotFoundError:
        raise DemonstrationError("file not found", path=path) from None
    import ezc3d

    try:
        return ezc3d.c3d(str(path), extract_forceplat_data=False)
    except (RuntimeError, IndexError, ValueError, OSError) as exc:  # ezc3d raises OSError for a bad file
        raise DemonstrationError(f"not a readable C3D file ({' '.join(str(exc).split())})", path=path) from None


def _markers(c3d, path) -> tuple:
    """(labels, points (frames, markers, 3) m with NaN where unseen, rate Hz, first frame)."""
    params = c3d["parameters"]["POINT"]
    labels = [str(s).strip() for s in params["LABELS"]["value"]]
    units = str(params["UNITS"]["value"][0]).strip().lower() if "UNITS" in params else "mm"
    if units not in UNITS_TO_M:
        raise DemonstrationError(f"POINT:UNITS is '{units}'; known: {sorted(UNITS_TO_M)}", path=path)
    rate = float(np.asarray(params["RATE"]["value"]).ravel()[0])
    if not (1.0 <= rate <= 10_000.0):
        raise DemonstrationError(f"POINT:RATE is {rate} Hz; expected 1 to 10000", path=path)
    data = c3d["data"]["points"]  # (4, markers, frames)
    p = np.transpose(np.asarray(data[:3], float), (2, 1, 0)) * UNITS_TO_M[units]
    residual = c3d["data"]["meta_points"]["residuals"] if "meta_points" in c3d["data"] else None
    if residual is not None and residual.size:
        p[np.transpose(np.asarray(residual, float)[0], (1, 0)) < 0] = np.nan
    p[np.all(p == 0.0, axis=2)] = np.nan  # some writers mark a lost marker by zeros
    return labels, p, rate, int(c3d["header"]["points"]["first_frame"])


def _frame_of(P: np.ndarray) -> np.ndarray:
    """Body frames (…, 4, 4) from the first three markers of clusters P (…, k, 3) (module docstring)."""
    o, a, b = P[..., 0, :], P[..., 1, :], P[..., 2, :]
    x = a - o
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    z = np.cross(x, b - o)
    z /= np.linalg.norm(z, axis=-1, keepdims=True)
    X = np.zeros(P.shape[:-2] + (4, 4))
    X[..., :3, 0], X[..., :3, 1], X[..., :3, 2], X[..., :3, 3], X[..., 3, 3] = x, np.cross(z, x), z, o, 1.0
    return X


def _kabsch(shape_B: np.ndarray, P: np.ndarray, seen: np.ndarray) -> tuple:
    """Least-squares (R_WB (n, 3, 3), p_WB (n, 3)) moving ``shape_B`` (k, 3) onto the seen markers of P (n, k, 3)."""
    w = seen.astype(float)[..., None]
    count = w.sum(axis=1)
    c_B = (w * shape_B).sum(axis=1) / count
    c_W = (w * np.nan_to_num(P)).sum(axis=1) / count
    H = np.einsum("nki,nkj->nij", w * (shape_B - c_B[:, None]), w * (np.nan_to_num(P) - c_W[:, None]))
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.transpose(Vt, (0, 2, 1)) @ np.transpose(U, (0, 2, 1))))
    D = np.zeros((len(P), 3, 3))
    D[:, 0, 0], D[:, 1, 1], D[:, 2, 2] = 1.0, 1.0, d
    R = np.transpose(Vt, (0, 2, 1)) @ D @ np.transpose(U, (0, 2, 1))
    return R, c_W - np.einsum("nij,nj->ni", R, c_B)


def _gaps(valid: np.ndarray) -> list:
    """(start, stop) frame index ranges (stop exclusive) where ``valid`` is False."""
    edges = np.diff(np.concatenate([[0], (~valid).astype(int), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


def body_trajectory(P: np.ndarray, *, name: str, t: np.ndarray, max_gap_s: float, first_frame: int,
                    path=None) -> BodyTrajectory:
    """Poses of one body from its markers' positions P (frames, k >= 3, 3) m, NaN where unseen."""
    seen = np.all(np.isfinite(P), axis=2)
    full = seen.all(axis=1)
    if not full.any():
        raise DemonstrationError(f"body '{name}': no frame shows all {P.shape[1]} of its markers, so its "
                                 f"shape cannot be measured", path=path)
    X_ref = _frame_of(P[full])
    local = np.einsum("nji,nkj->nki", X_ref[:, :3, :3], P[full] - X_ref[:, None, :3, 3])  # markers in B
    shape_B = np.median(local, axis=0)
    valid = seen.sum(axis=1) >= 3
    R = np.tile(np.eye(3), (len(P), 1, 1))
    p = np.zeros((len(P), 3))
    R[valid], p[valid] = _kabsch(shape_B, P[valid], seen[valid])
    for start, stop in _gaps(valid):
        if start == 0 or stop == len(P) or t[stop] - t[start - 1] > max_gap_s + 1e-9:
            raise DemonstrationError(
                f"body '{name}': frames {first_frame + start + 1} to {first_frame + stop} "
                f"({t[start]:.3f} to {t[stop - 1]:.3f} s) show fewer than 3 of its markers; "
                + ("a gap at the start or end cannot be bridged" if start == 0 or stop == len(P)
                   else f"longer than the {max_gap_s} s that may be bridged"), path=path)
    q = rot.make_continuous(rot.from_rotation_matrix(R))
    q[~valid] = np.nan
    for start, stop in _gaps(valid):
        u = (t[start:stop] - t[start - 1]) / (t[stop] - t[start - 1])
        p[start:stop] = p[start - 1] + u[:, None] * (p[stop] - p[start - 1])
        q[start:stop] = rot.slerp(q[start - 1], q[stop], u)
    return BodyTrajectory(p, q, visible=valid, name=name)


def _gripper(c3d, source: GripperSource, t: np.ndarray, rate: float, first_frame: int, path) -> np.ndarray | None:
    if source.analog is not None:
        labels = [str(s).strip() for s in c3d["parameters"]["ANALOG"]["LABELS"]["value"]]
        if source.analog not in labels:
            raise DemonstrationError(f"no analog channel '{source.analog}' (channels: {', '.join(labels)})", path=path)
        a = np.asarray(c3d["data"]["analogs"], float)[0, labels.index(source.analog)]
        per_frame = len(a) // len(t)
        if per_frame < 1:
            raise DemonstrationError(f"analog channel '{source.analog}' has {len(a)} samples for {len(t)} frames",
                                     path=path)
        mean = a[: per_frame * len(t)].reshape(len(t), per_frame).mean(axis=1)
        return (mean > source.threshold).astype(float)
    if source.close_event is None and source.open_event is None:
        return None
    events = c3d["parameters"].get("EVENT", {})
    labels = [str(s).strip() for s in events["LABELS"]["value"]] if "LABELS" in events else []
    times = np.asarray(events["TIMES"]["value"], float) if "TIMES" in events else np.zeros((2, 0))
    seconds = times[0] * 60.0 + times[1] if times.size else np.zeros(0)
    changes = sorted((s, 1.0 if lab == source.close_event else 0.0) for lab, s in zip(labels, seconds)
                     if lab in (source.close_event, source.open_event))
    if not changes:
        raise DemonstrationError(f"no event labelled '{source.close_event}' or '{source.open_event}' "
                                 f"(events: {', '.join(sorted(set(labels))) or 'none'})", path=path)
    g = np.zeros(len(t))
    t_file = t + first_frame / rate
    for s, value in changes:
        g[t_file >= s - 0.5 / rate] = value
    return g


def read_c3d_demonstration(path, bodies: dict, *, max_gap_s: float = 0.1,
                           gripper: GripperSource = GripperSource()) -> Demonstration:
    """A :class:`Demonstration` from a C3D file; ``bodies`` maps body names to >= 3 marker labels each."""
    if "device" not in bodies:
        raise DemonstrationError("the bodies must include 'device' (the demonstration tool)", path=path)
    c3d = _read(path)
    labels, P, rate, first = _markers(c3d, path)
    t = np.arange(P.shape[0]) / rate
    out = {}
    for name, markers in bodies.items():
        if len(markers) < 3 or len(set(markers)) != len(markers):
            raise DemonstrationError(f"body '{name}' needs >= 3 distinct markers; got {list(markers)}", path=path)
        missing = [m for m in markers if m not in labels]
        if missing:
            raise DemonstrationError(f"body '{name}': no marker {', '.join(missing)} in the file "
                                     f"(markers: {', '.join(labels)})", path=path)
        idx = [labels.index(m) for m in markers]
        out[name] = body_trajectory(P[:, idx], name=name, t=t, max_gap_s=max_gap_s, first_frame=first, path=path)
    return Demonstration(t=t, bodies=out, gripper=_gripper(c3d, gripper, t, rate, first, path), source=str(path))
