"""NPZ storage of HAP maps: schema ``lfdia-hap-map`` v2, fingerprints, no pickle.

The file holds the per-pose stage (with every branch's clearance), every
subspace, R*'s status, configurations and clearance per pose, plus a JSON
``meta`` entry: schema, scenario name, parameters, build time, gripper
opening, fingerprints of the robot, scene and task space (:mod:`.hashing`)
and the dynamic objects present when saved (re-applied on load).

Version 1 maps (before issue 19) have no clearances and were built without
the clearance margin and the same-orientation eps bound: they are refused
with a message to rebuild them (their R* is not the one the parameters now
define, so no migration can be exact).
"""

from __future__ import annotations

import dataclasses
import io
import json
from pathlib import Path

import numpy as np

from lfdia_drake.common.atomic_io import atomic_write_bytes
from lfdia_drake.common.errors import ScenarioError, SchemaError
from lfdia_drake.hap.parameters import HapParameters
from lfdia_drake.hap.propagation import Subspace
from lfdia_drake.hap.task_space import HapTaskSpace

SCHEMA = {"name": "lfdia-hap-map", "version": 2}
_SUB = ("configuration", "branch", "parent", "cost")


def save_map(hap_map, path) -> Path:
    return _write_npz(path, map_arrays(hap_map))


def _write_npz(path, arrays: dict) -> Path:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return atomic_write_bytes(path, buf.getvalue())


def map_arrays(hap_map) -> dict:
    """The NPZ entries of one map (``meta`` a JSON string)."""
    m = hap_map
    meta = {
        "schema": SCHEMA,
        "scenario": m.scenario.name,
        "parameters": m.parameters.as_dict(),
        "build_time_s": m.build_time_s,
        "gripper_opening_m": m.gripper_opening,
        "frame": m.task_space.frame,
        "fingerprints": m.fingerprints,
        "dynamic_objects": [dataclasses.asdict(o) for o in m.dynamic_objects],
        "roots": [int(s.root) for s in m.subspaces],
        "objectives": [float(s.objective) for s in m.subspaces],
        "subspace_sizes": m.subspace_sizes,
        "r_star_subspace": m.r_star_subspace,
    }
    arrays = {
        "positions": m.positions, "quaternions": m.quaternions, "branches": m.branches,
        "n_ik": m.n_ik, "free": m.free, "lower": m.lower, "upper": m.upper, "status": m.status,
        "branch_clearance": m.branch_clearance, "clearance": m.clearance, "configurations": m.configurations,
        "meta": np.array(json.dumps(meta)),
    }
    for name in _SUB:
        arrays[f"subspace_{name}"] = np.stack([getattr(s, name) for s in m.subspaces])
    return arrays


def read_npz(path) -> dict:
    """All arrays of an NPZ file (no pickle); SchemaError if unreadable."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise SchemaError(f"{path}: file not found") from None
    except (OSError, ValueError) as exc:
        raise SchemaError(f"{path}: not a HAP map NPZ ({exc})") from None


def read_meta(path) -> tuple[dict, dict]:
    """(meta, arrays) of a map file; SchemaError if it is not one."""
    return parse_map_arrays(read_npz(path), path)


def parse_map_arrays(arrays: dict, path, *, part: str = "") -> tuple[dict, dict]:
    """(meta, arrays) of one map's NPZ entries (``part`` names it inside a multi-direction file)."""
    path = Path(path)
    arrays = dict(arrays)
    if "meta" not in arrays:
        raise SchemaError(f"{path}: not a HAP map (no 'meta' entry)")
    try:
        meta = json.loads(str(arrays.pop("meta")))
    except json.JSONDecodeError as exc:
        raise SchemaError(f"{path}: 'meta' is not valid JSON ({exc})") from None
    s = meta.get("schema")
    if isinstance(s, dict) and s.get("name") == "lfdia-hap-directions" and not part:
        raise SchemaError(f"{path}: a multi-direction map ({len(meta.get('directions', []))} task spaces); "
                          f"load it with lfdia_drake.hap.load_map_file or MultiDirectionMap.load")
    if not isinstance(s, dict) or s.get("name") != SCHEMA["name"]:
        raise SchemaError(f"{path}: schema is {s!r}, expected name '{SCHEMA['name']}'")
    if s.get("version") == 1:
        raise SchemaError(f"{path}: schema '{SCHEMA['name']}' version 1 predates clearance margins and the "
                          f"same-orientation eps bound (issue 19); rebuild the map with "
                          f"'lfdia hap --scenario {meta.get('scenario', 'NAME')} --out {path.name}'")
    if s.get("version") != SCHEMA["version"]:
        raise SchemaError(f"{path}: schema '{SCHEMA['name']}' version {s.get('version')!r} is not supported "
                          f"(known: [{SCHEMA['version']}])")
    missing = [k for k in ("positions", "quaternions", "branches", "n_ik", "free", "lower", "upper",
                           "branch_clearance", "clearance", "configurations", "status")
               + tuple(f"subspace_{n}" for n in _SUB) if k not in arrays]
    if missing:
        raise SchemaError(f"{path}: HAP map{' ' + part if part else ''} lacks array(s) {', '.join(missing)}")
    return meta, arrays


def load_map_parts(path, *, scenario, task_space=None, parsed=None) -> tuple[dict, list]:
    """(HapMap keyword arguments, dynamic objects to re-apply) of the map file at ``path``
    (or of ``parsed`` = (meta, arrays) of one part of it)."""
    from lfdia_drake.hap.hashing import model_fingerprints
    from lfdia_drake.hap.task_space import task_space_of
    from lfdia_drake.hap.worker import collision_model, static_scenario_yaml
    from lfdia_drake.robot.scenario import DynamicObject

    meta, a = read_meta(path) if parsed is None else parsed
    ts = HapTaskSpace(positions=a["positions"], quaternions=a["quaternions"], frame=meta["frame"])
    opening = float(meta["gripper_opening_m"])
    model = collision_model(static_scenario_yaml(scenario), opening)
    expected = task_space if task_space is not None else (
        task_space_of(scenario) if scenario.task_space is not None else ts)
    mine = model_fingerprints(model, expected)
    theirs = meta.get("fingerprints") or {}
    differ = [k for k in ("robot", "scene", "task_space") if mine.get(k) != theirs.get(k)]
    if differ:
        prints = ", ".join(f"{d} {str(theirs.get(d, '?'))[:12]} vs {mine[d][:12]}" for d in differ)
        raise ScenarioError(
            f"{path}: the map (built for scenario '{meta.get('scenario')}') does not match scenario "
            f"'{scenario.name}': different {', '.join(d.replace('_', ' ') for d in differ)} "
            f"(fingerprints of map vs scenario: {prints})")
    subspaces = [
        Subspace(configuration=a["subspace_configuration"][k], branch=a["subspace_branch"][k],
                 parent=a["subspace_parent"][k], cost=a["subspace_cost"][k], root=int(meta["roots"][k]),
                 objective=float(meta["objectives"][k]))
        for k in range(len(meta["roots"]))
    ]
    kwargs = dict(scenario=scenario, task_space=ts, parameters=HapParameters.from_dict(meta["parameters"]),
                  branches=a["branches"], n_ik=a["n_ik"], free=a["free"], branch_clearance=a["branch_clearance"],
                  subspaces=subspaces, lower=a["lower"],
                  upper=a["upper"], build_time_s=float(meta["build_time_s"]), gripper_opening=opening,
                  fingerprints=theirs)
    return kwargs, [DynamicObject(**d) for d in meta.get("dynamic_objects", [])]
