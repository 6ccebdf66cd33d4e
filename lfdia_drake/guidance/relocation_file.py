"""The relocation chosen in the operator interface (thesis Section 6.4, Fig. 6.7), as JSON.

``relocation.json`` holds, per moved object (``workpiece``,
``assembly_point``), its new position (m, W) and absolute yaw about W z
(deg); the tilt of the object stays as demonstrated. Schema
``lfdia.relocation`` version 1.
"""

from __future__ import annotations

import numpy as np

from lfdia_drake.common.atomic_io import read_json, schema, write_json
from lfdia_drake.common.errors import InputError

SCHEMA = "lfdia.relocation"
OBJECTS = ("workpiece", "assembly_point")


def save_relocation(path, placements: dict):
    """Write ``{name: (xyz (3,) m, yaw_deg)}`` atomically."""
    data = {"schema": schema(SCHEMA)}
    for name, (xyz, yaw) in placements.items():
        if name not in OBJECTS:
            raise InputError(f"relocation of {name!r}: only {', '.join(OBJECTS)} can be relocated")
        v = np.asarray(xyz, float).reshape(3)
        if not (np.all(np.isfinite(v)) and np.isfinite(yaw)):
            raise InputError(f"relocation of {name}: position {v} and yaw {yaw} must be finite")
        data[name] = {"position_m": v.tolist(), "yaw_deg": float(yaw)}
    return write_json(path, data)


def load_relocation(path) -> dict:
    """``{name: (xyz (3,), yaw_deg)}`` from :func:`save_relocation`'s file."""
    data = read_json(path, schema=SCHEMA)
    return {k: (np.asarray(data[k]["position_m"], float), float(data[k]["yaw_deg"])) for k in OBJECTS if k in data}


def relocation_for(task, placements: dict):
    """A :class:`lfdia_drake.mtm.task.Relocation` of ``task`` from placements (tilt as demonstrated)."""
    from lfdia_drake.mtm.task import Relocation, pose_from_xyz_yaw

    poses = {}
    for name, (xyz, yaw) in placements.items():
        if name not in task.objects:
            raise InputError(f"relocation of {name}: the task has no {name} (objects: {', '.join(task.objects)})")
        poses[name] = pose_from_xyz_yaw(xyz, yaw, task.objects[name][1])
    return Relocation(**poses)
