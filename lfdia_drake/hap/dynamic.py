"""Run-time objects and the map (thesis Section 3.3, last paragraph).

Adding an object re-checks only what it can touch: the IK branches and the
map's tree edges whose robot bounding spheres (:mod:`.bounding`) meet the
object's bounding box get an exact SceneGraph check with the object in the
scene; nothing is recomputed. What the objects block is kept per key, so
removing an object re-checks only what it blocked against the objects that
remain, and removing all of them restores the static map exactly.

Keys: a configuration is (pose i, branch b), flat ``i * 8 + b`` (a mapped
configuration is a 2 pi shift of a branch, the same physical arm); a tree
edge is (subspace k, child pose v), flat ``k * N + v``, the segment from
the parent's configuration to v's, checked at the map's resolution.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from lfdia_drake.hap.bounding import RobotSpheres, object_box, spheres_touch_box
from lfdia_drake.hap.ik_stage import MAX_BRANCHES
from lfdia_drake.hap.propagation import segment_samples


class DynamicState:
    """Blocked configurations and tree edges of a map under run-time objects."""

    def __init__(self, hap_map):
        from lfdia_drake.robot.collision import CollisionModel

        self.map = hap_map
        static = dataclasses.replace(hap_map.scenario, dynamic_objects=[])
        self.model = CollisionModel(static, gripper_opening=hap_map.gripper_opening)
        self.spheres = RobotSpheres(self.model)
        m = hap_map
        N, K = len(m.branches), len(m.subspaces)
        self.n_cfg = N * MAX_BRANCHES
        free_flat = m.free.reshape(-1)
        self.cfg_keys = np.flatnonzero(free_flat)
        self.cfg_q = m.branches.reshape(-1, 6)[self.cfg_keys]
        self.cfg_centres = self.spheres.centres(self.cfg_q).astype(np.float32)
        # tree edges: interior samples of each segment, bounded by one sphere per geometry
        edge_keys, samples, owner = [], [], []
        step = m.parameters.interpolation_step_rad
        for k, s in enumerate(m.subspaces):
            for v in np.flatnonzero(s.parent >= 0):
                u = s.parent[v]
                S = segment_samples(s.configuration[u], s.configuration[v] - s.configuration[u], step, interior=True)
                if len(S):
                    edge_keys.append(k * N + v)
                    samples.append(S)
                    owner.append(np.full(len(S), len(edge_keys) - 1))
        self.edge_keys = np.array(edge_keys, dtype=np.int64)
        self.edge_samples = samples
        if samples:
            S = np.concatenate(samples)
            own = np.concatenate(owner)
            c = self.spheres.centres(S)
            lo = np.full((len(edge_keys),) + c.shape[1:], np.inf)
            hi = np.full_like(lo, -np.inf)
            np.minimum.at(lo, own, c)
            np.maximum.at(hi, own, c)
            self.edge_centre = (0.5 * (lo + hi)).astype(np.float32)
            self.edge_radius = (0.5 * np.linalg.norm(hi - lo, axis=-1) + self.spheres.radius).astype(np.float32)
        else:
            self.edge_centre = np.zeros((0, len(self.spheres.radius), 3), np.float32)
            self.edge_radius = np.zeros((0, len(self.spheres.radius)), np.float32)
        self.blocked_cfg = np.zeros(self.n_cfg, dtype=bool)
        self.blocked_edge = np.zeros(K * N, dtype=bool)
        self.objects: dict = {}
        self.candidates: dict = {}  # name -> (config keys, edge positions) inside its bounding box

    # -- broad phase ------------------------------------------------------------

    def _candidates(self, obj):
        box = object_box(obj)
        r = self.spheres.radius.astype(np.float32)
        cfg = np.flatnonzero(spheres_touch_box(self.cfg_centres, r, box))
        if len(self.edge_centre):
            p, R, h = box
            local = (self.edge_centre - p) @ R
            gap = np.maximum(np.abs(local) - h, 0.0)
            edge = np.flatnonzero(np.any(np.sum(gap * gap, axis=-1) <= self.edge_radius ** 2, axis=-1))
        else:
            edge = np.zeros(0, dtype=np.int64)
        return cfg, edge

    # -- exact checks ---------------------------------------------------------------

    def _check_cfg(self, positions) -> np.ndarray:
        if len(positions) == 0:
            return np.zeros(0, dtype=bool)
        return self.model.in_collision_batch(self.cfg_q[positions])

    def _check_edges(self, positions) -> np.ndarray:
        out = np.zeros(len(positions), dtype=bool)
        for j, e in enumerate(positions):
            out[j] = bool(self.model.in_collision_batch(self.edge_samples[e]).any())
        return out

    # -- updates ----------------------------------------------------------------------

    def add(self, obj) -> None:
        self.model.add_dynamic_object(obj)
        self.objects[obj.name] = obj
        cfg, edge = self._candidates(obj)
        self.candidates[obj.name] = (cfg, edge)
        keys = self.cfg_keys[cfg]
        todo = cfg[~self.blocked_cfg[keys]]
        self.blocked_cfg[self.cfg_keys[todo[self._check_cfg(todo)]]] = True
        ekeys = self.edge_keys[edge]
        todo = edge[~self.blocked_edge[ekeys]]
        self.blocked_edge[self.edge_keys[todo[self._check_edges(todo)]]] = True

    def remove(self, name: str):
        obj = self.model.remove_dynamic_object(name)
        del self.objects[name]
        cfg, edge = self.candidates.pop(name)
        # what this object may have blocked: re-check against the objects that remain
        todo = cfg[self.blocked_cfg[self.cfg_keys[cfg]]]
        still = self._check_cfg(todo) if self.objects else np.zeros(len(todo), bool)
        self.blocked_cfg[self.cfg_keys[todo[~still]]] = False
        todo = edge[self.blocked_edge[self.edge_keys[edge]]]
        still = self._check_edges(todo) if self.objects else np.zeros(len(todo), bool)
        self.blocked_edge[self.edge_keys[todo[~still]]] = False
        return obj
