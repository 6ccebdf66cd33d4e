"""HAP maps of several nominal directions (thesis Section 7.2.3).

The thesis' guidance is limited to poses about one nominal direction: near
a point, rotating the tool one way may be reproducible while rotating it
the other way needs a large joint change. Its workaround is several task
spaces, one per nominal direction. A scenario lists them in
``task_spaces:`` (:func:`lfdia_drake.robot.scenario.task_spaces_of`); each
gets its own eps-GHA map and R* (:func:`build_direction_maps`), held by a
:class:`MultiDirectionMap`.

The container has the attributes the guidance view reads of a
:class:`~.map.HapMap` over the concatenated poses (``positions``,
``quaternions``, ``forward_axes``, ``status``, ``in_r_star``; pose index of
direction k's pose i = ``offsets[k] + i``), plus ``direction_of_pose``
and, per pose, the IK branches, their ``free`` flags and their closed-form
branch ids (:func:`~lfdia_drake.robot.kinematics.configuration_branch`),
which the view's branch rule needs. Dynamic objects update every
direction's map.

Storage: one NPZ of schema ``lfdia-hap-directions`` v1 whose entries are
each direction's ``lfdia-hap-map`` v3 entries (with their digests)
prefixed ``d{k}/`` plus a JSON ``meta`` (schema, scenario, names,
directions, the digest of the rest of it). A one-direction scenario keeps
writing plain ``lfdia-hap-map`` files; :func:`load_map_file` reads either
kind.
"""

from __future__ import annotations

import json

import numpy as np

from lfdia_drake.common.errors import ScenarioError, SchemaError
from lfdia_drake.hap.map import HapMap

SCHEMA = {"name": "lfdia-hap-directions", "version": 1}


class MultiDirectionMap:
    """One :class:`HapMap` per nominal direction (see the module docstring).

    Parameters
    ----------
    maps : list of HapMap, one per task space, in the scenario's order
    names : list of str, the task spaces' names
    directions : (D, 3) nominal tool z axes in W (unit)
    """

    def __init__(self, maps, names, directions):
        self.maps = list(maps)
        self.names = [str(n) for n in names]
        self.directions = np.asarray(directions, dtype=float).reshape(-1, 3)
        self.directions /= np.linalg.norm(self.directions, axis=1, keepdims=True)
        if not (len(self.maps) == len(self.names) == len(self.directions)) or not self.maps:
            raise ScenarioError(f"MultiDirectionMap: {len(self.maps)} maps, {len(self.names)} names and "
                                f"{len(self.directions)} directions; expected one of each per task space (>= 1)")
        sizes = [len(m) for m in self.maps]
        self.offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self.direction_of_pose = np.repeat(np.arange(len(self.maps)), sizes)
        self.positions = np.concatenate([m.positions for m in self.maps])
        self.quaternions = np.concatenate([m.quaternions for m in self.maps])
        self.forward_axes = np.concatenate([m.forward_axes for m in self.maps])
        self.branches = np.concatenate([m.branches for m in self.maps])
        self.n_ik = np.concatenate([m.n_ik for m in self.maps])
        from lfdia_drake.robot.kinematics import configuration_branch

        # ids of the stored branches (NaN rows -1): the branch rule of the guidance view
        self.branch_ids = configuration_branch(self.branches)
        self._collect()

    def _collect(self) -> None:
        self.status = np.concatenate([m.status for m in self.maps])
        self.in_r_star = np.concatenate([m.in_r_star for m in self.maps])
        self.free = np.concatenate([self._free_now(m) for m in self.maps])
        self.r_star_branch = np.concatenate([_r_star_branch(m) for m in self.maps])

    @staticmethod
    def _free_now(m: HapMap) -> np.ndarray:
        """Branches free of the static scene and of the dynamic objects present now."""
        dyn = m._dynamic
        return m.free if dyn is None else m.free & ~dyn.blocked_cfg.reshape(m.free.shape)

    def __len__(self) -> int:
        return len(self.positions)

    @property
    def scenario(self):
        return self.maps[0].scenario

    @property
    def scenario_name(self) -> str:
        return self.maps[0].scenario.name

    @property
    def task_space(self):
        return self.maps[0].task_space

    @property
    def build_time_s(self) -> float:
        return float(sum(m.build_time_s for m in self.maps))

    def direction_poses(self, k: int) -> slice:
        """Pose indices (a slice of the concatenation) of direction k."""
        return slice(int(self.offsets[k]), int(self.offsets[k + 1]))

    # -- dynamic objects: every direction's map ------------------------------------
    def set_dynamic_object(self, obj) -> np.ndarray:
        """Add or move ``obj`` in every direction's map; indices (concatenated) of the poses that changed."""
        changed = [m.set_dynamic_object(obj) + self.offsets[k] for k, m in enumerate(self.maps)]
        self._collect()
        return np.concatenate(changed)

    def remove_dynamic_object(self, name: str) -> np.ndarray:
        changed = [m.remove_dynamic_object(name) + self.offsets[k] for k, m in enumerate(self.maps)]
        self._collect()
        return np.concatenate(changed)

    @property
    def dynamic_objects(self) -> list:
        return self.maps[0].dynamic_objects

    def prepare_dynamic(self) -> None:
        for m in self.maps:
            m.prepare_dynamic()

    # -- storage -------------------------------------------------------------------
    def save(self, path) -> None:
        """One NPZ (schema ``lfdia-hap-directions`` v1) atomically; no pickle."""
        from lfdia_drake.hap.storage import _write_npz, map_arrays

        from lfdia_drake.hap.storage import _meta_sha256

        meta = {"schema": SCHEMA, "scenario": self.scenario_name, "names": self.names,
                "directions": self.directions.tolist()}
        meta["sha256"] = {"meta": _meta_sha256(meta)}  # each part's meta holds its arrays' digests
        arrays = {"meta": np.array(json.dumps(meta))}
        for k, m in enumerate(self.maps):
            arrays.update({f"d{k}/{key}": v for key, v in map_arrays(m).items()})
        _write_npz(path, arrays)

    @classmethod
    def load(cls, path, *, scenario) -> "MultiDirectionMap":
        """Read a file written by :meth:`save` for ``scenario`` (its ``task_spaces``, in order).

        Raises ScenarioError when the file's task spaces, robot or scene differ
        from the scenario's, SchemaError for files of another kind or version.
        """
        from lfdia_drake.hap.storage import read_npz

        return _from_arrays(cls, read_npz(path), path, scenario)


def _from_arrays(cls, arrays: dict, path, scenario) -> MultiDirectionMap:
    from lfdia_drake.hap.storage import load_map_parts, parse_map_arrays
    from lfdia_drake.hap.task_space import task_space_from
    from lfdia_drake.robot.scenario import task_spaces_of

    meta = _meta(arrays, path)
    names = list(meta.get("names", []))
    spaces = task_spaces_of(scenario)
    mine = [ts.name for ts in spaces]
    if not scenario.task_spaces:
        raise ScenarioError(f"{path}: a map of {len(names)} task spaces ({', '.join(names)}), but scenario "
                            f"'{scenario.name}' has one task_space; give its own map or rebuild with 'lfdia hap'")
    if names != mine:
        raise ScenarioError(f"{path}: the map's task spaces ({', '.join(names)}) are not the task_spaces of "
                            f"scenario '{scenario.name}' ({', '.join(mine)}); rebuild it with 'lfdia hap'")
    maps = []
    for k, ts in enumerate(spaces):
        prefix = f"d{k}/"
        part = {key[len(prefix):]: v for key, v in arrays.items() if key.startswith(prefix)}
        parsed = parse_map_arrays(part, path, part=f"'{names[k]}'")
        kwargs, objects = load_map_parts(path, scenario=scenario, task_space=task_space_from(ts), parsed=parsed)
        m = HapMap(**kwargs)
        for obj in objects:
            m.set_dynamic_object(obj)
        maps.append(m)
    return cls(maps, names, meta["directions"])


def _meta(arrays: dict, path) -> dict:
    from lfdia_drake.common.json_schema import parse_json_text, validate
    from lfdia_drake.hap.storage import _meta_sha256

    if "meta" not in arrays:
        raise SchemaError(f"{path}: not a HAP map (no 'meta' entry)")
    meta = parse_json_text(str(arrays["meta"]), where=f"{path}: meta")
    s = meta.get("schema") if isinstance(meta, dict) else None
    if s != SCHEMA:
        raise SchemaError(f"{path}: schema is {s!r}, expected {SCHEMA!r}")
    validate(meta, _META_SCHEMA, where=f"{path}: meta")
    if meta["sha256"].get("meta") != _meta_sha256(meta):
        raise SchemaError(f"{path}: 'meta' is not the one saved (sha256 differs): the file was edited or damaged")
    if len(meta["names"]) != len(meta["directions"]):
        raise SchemaError(f"{path}: meta has {len(meta['names'])} names and {len(meta['directions'])} directions")
    return meta


_META_SCHEMA = {
    "type": "object",
    "required": ["scenario", "names", "directions", "sha256"],
    "properties": {
        "scenario": {"type": "string"},
        "names": {"type": "array", "minItems": 1, "items": {"type": "string"}},
        "directions": {"type": "array", "items": {"type": "array", "minItems": 3, "maxItems": 3,
                                                  "items": {"type": "number"}}},
        "sha256": {"type": "object", "additionalProperties": {"type": "string"}},
    },
}


def _schema_name(arrays: dict, path):
    """The ``schema.name`` of an NPZ's ``meta`` (None when it has none; the loader then says why)."""
    from lfdia_drake.common.json_schema import parse_json_text

    if "meta" not in arrays:
        return None
    try:
        meta = parse_json_text(str(arrays["meta"]), where=f"{path}: meta")
    except SchemaError:
        return None
    s = meta.get("schema") if isinstance(meta, dict) else None
    return s.get("name") if isinstance(s, dict) else None


def _r_star_branch(m: HapMap) -> np.ndarray:
    """(N,) index into the pose's stored branches of R*'s configuration (-1 outside R*)."""
    out = np.full(len(m), -1, dtype=np.int64)
    out[m.in_r_star] = m.subspaces[m.r_star_subspace].branch[m.in_r_star]
    return out


def build_direction_maps(scenario, *, progress=None, **kwargs) -> MultiDirectionMap:
    """One eps-GHA map per task space of ``scenario`` (``task_spaces`` or its one ``task_space``).

    ``kwargs`` go to :func:`~.builder.build_hap_map` (parameters, executor,
    gripper_opening, ik); ``progress(stage, done, total)`` sees stages
    prefixed with the task space's name.
    """
    from lfdia_drake.hap.builder import build_hap_map
    from lfdia_drake.hap.task_space import task_space_from
    from lfdia_drake.robot.scenario import nominal_direction, task_spaces_of

    spaces = task_spaces_of(scenario)
    if not spaces:
        raise ScenarioError(f"scenario '{scenario.name}': no task_space or task_spaces (HAP needs one)")
    report = progress or (lambda stage, done, total: None)
    maps = []
    for ts in spaces:
        name = ts.name or "task_space"
        maps.append(build_hap_map(scenario, task_space=task_space_from(ts),
                                  progress=lambda s, d, n, name=name: report(f"{name}: {s}", d, n), **kwargs))
    return MultiDirectionMap(maps, [ts.name or "task_space" for ts in spaces],
                             [nominal_direction(ts) for ts in spaces])


def load_map_file(path, *, scenario):
    """A :class:`HapMap` (schema ``lfdia-hap-map``) or :class:`MultiDirectionMap` file for ``scenario``."""
    from lfdia_drake.hap.storage import read_npz

    arrays = read_npz(path)
    kind = _schema_name(arrays, path)
    if kind == SCHEMA["name"]:
        return _from_arrays(MultiDirectionMap, arrays, path, scenario)
    if scenario.task_spaces:
        raise ScenarioError(f"{path}: a one-direction map, but scenario '{scenario.name}' has "
                            f"{len(scenario.task_spaces)} task_spaces; rebuild it with 'lfdia hap'")
    return HapMap.load(path, scenario=scenario)


__all__ = ["MultiDirectionMap", "build_direction_maps", "load_map_file"]
