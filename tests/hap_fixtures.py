"""Shared HAP maps for the tests (built once per session)."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from lfdia_drake.common.rotations import from_axis_angle, multiply
from lfdia_drake.hap import HapTaskSpace, build_hap_map
from lfdia_drake.robot.scenario import TaskSpace, load_builtin_scenario

DOWN = np.array([0.0, 1.0, 0.0, 0.0])  # tool z along -W z


def wall_scenario():
    return load_builtin_scenario("chapter3_wall")


@functools.lru_cache(maxsize=None)
def wall_map():
    """The chapter3_wall reference task space (1,400 poses), default parameters."""
    return build_hap_map(wall_scenario())


def small_wall_scenario():
    """chapter3_wall with a coarser task space (0.15 m grid, 2 orientations): 7 x 5 x 3 x 2 = 210 poses."""
    s = wall_scenario()
    ts = s.task_space
    small = TaskSpace(lower=[-0.45, -0.85, 0.15], upper=[0.45, -0.25, 0.45], step=0.15,
                      orientations=list(ts.orientations[:2]), frame=ts.frame)
    return dataclasses.replace(s, task_space=small)


def tiny_task_space():
    """Poses with known answers in the wall scene.

    0..7  a 2 x 2 x 2 grid (x 0.4/0.5, y -0.35/-0.45, z 0.3/0.4 m), tool down, free of the wall: R*
    8     flange over the wall top (0, -0.35, 0.2), tool down: the gripper is in the wall for every branch
    9     1.2 m from the base: out of reach
    10    grid pose 0 with the tool turned half a turn about its own axis: reachable, but only by a
          wrist flip or a half turn of wrist 3 from any neighbour's configuration
    """
    grid = np.array([[x, y, z] for x in (0.4, 0.5) for y in (-0.35, -0.45) for z in (0.3, 0.4)])
    flip = multiply(DOWN, from_axis_angle([0.0, 0.0, 1.0], np.pi))
    positions = np.vstack([grid, [[0.0, -0.35, 0.2]], [[1.2, 0.0, 0.3]], grid[:1]])
    quats = np.vstack([np.tile(DOWN, (len(grid), 1)), DOWN, DOWN, flip])
    return HapTaskSpace(positions=positions, quaternions=quats, frame="flange")


def npz_arrays(path) -> dict:
    """Every array of an NPZ file (a saved map), to edit in a test."""
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def write_edited_map(path, arrays: dict, *, meta=None, rehash: bool = False):
    """Write ``arrays`` (and ``meta``, a dict, if given) as a map NPZ. ``rehash``: store the digests of the
    edited arrays, as a careful forger would, so that only the consistency checks can tell."""
    import json

    from lfdia_drake.hap.storage import _meta_sha256, _sha256

    arrays = dict(arrays)
    meta = json.loads(str(arrays["meta"])) if meta is None else dict(meta)
    if rehash:
        digests = {k: _sha256(v) for k, v in arrays.items() if k != "meta"}
        digests["meta"] = _meta_sha256(meta)
        meta["sha256"] = digests
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(path, **arrays)
    return path
