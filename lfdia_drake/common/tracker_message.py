"""The tracker message: Drake's ``drake.lcmt_viewer_draw``, one per tracker frame.

Fields used: ``timestamp`` (int64, tracker time, ms), ``num_links``,
``link_name[i]`` (a tracked body's name), ``robot_num[i]`` (0, unused),
``position[i]`` (float[3], m, in W) and ``quaternion[i]`` (float[4], w, x,
y, z). The guidance view (``lfdia gui --source lcm:``), the closed loop's
tracked poses (``lfdia reproduce --track lcm:``) and the stand-in's
publisher (``lfdia ur-sim --publish-tracking``) all read or write it here.
"""

from __future__ import annotations

import numpy as np

from lfdia_drake.common.errors import InputError


def encode_tracker_message(poses: dict, *, timestamp_ms: int = 0) -> bytes:
    """``lcmt_viewer_draw`` bytes of ``{name: (p (3,) m, q (4,) wxyz)}``."""
    from drake import lcmt_viewer_draw

    msg = lcmt_viewer_draw()
    msg.timestamp = int(timestamp_ms)
    msg.num_links = len(poses)
    msg.link_name = list(poses)
    msg.robot_num = [0] * len(poses)
    msg.position = [[float(v) for v in np.asarray(p, float).reshape(3)] for p, _ in poses.values()]
    msg.quaternion = [[float(v) for v in np.asarray(q, float).reshape(4)] for _, q in poses.values()]
    return msg.encode()


def decode_tracker_message(data: bytes) -> tuple:
    """``(timestamp_ms, {name: (p, q)})`` of an ``lcmt_viewer_draw`` message; quaternions normalised."""
    from drake import lcmt_viewer_draw

    try:
        msg = lcmt_viewer_draw.decode(data)
    except ValueError as exc:
        raise InputError(f"tracker message is not an lcmt_viewer_draw: {exc}") from None
    poses = {}
    for i, name in enumerate(msg.link_name):
        p, q = np.array(msg.position[i], float), np.array(msg.quaternion[i], float)
        n = np.linalg.norm(q)
        if not (np.all(np.isfinite(p)) and np.isfinite(n) and n > 1e-9):
            raise InputError(f"tracker message: body '{name}' has pose {p}, {q}; need finite values, non-zero q")
        poses[name] = (p, q / n)
    return msg.timestamp, poses
