"""Run-time objects and the map (thesis Section 3.3, last paragraph).

Adding an object re-checks only what it can touch: the IK branches and the
map's tree edges whose robot bounding spheres (:mod:`.bounding`) meet the
object's bounding box get an exact SceneGraph check with the object in the
scene; nothing is recomputed. What the objects block is kept per key, so
removing an object re-checks only what it blocked against the objects that
remain, and removing all of them restores the static map exactly.

A configuration is blocked when it touches an object or comes closer to it
than the map's clearance margin (``HapParameters.clearance_margin_m``, the
same test as the static build's); edge samples are checked for contact, as
in the build.

The thesis removes from R* the mapped configurations that collide; here a
subspace also loses the parts that only a blocked configuration or tree
edge connected to the rest (:meth:`HapMap._effective`), so every pose left
in R* is still joined to its neighbours by eps-close, collision-free
segments.

Keys: a configuration is (pose i, branch b), flat ``i * 8 + b`` (a mapped
configuration is a 2 pi shift of a branch, the same physical arm); a tree
edge is (subspace k, child pose v), flat ``k * N + v``, the segment from
the parent's configuration to v's, checked at the map's resolution.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from lfdia_drake.hap.bounding import RobotSpheres, object_box, sphere_bounds, spheres_touch_box
from lfdia_drake.hap.ik_stage import MAX_BRANCHES
from lfdia_drake.hap.propagation import segment_samples


class DynamicState:
    """Blocked configurations and tree edges of a map under run-time objects."""

    def __init__(self, hap_map):
        from lfdia_drake.robot.collision import CollisionModel

        self.map = hap_map
        self.margin = float(hap_map.parameters.clearance_margin_m)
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
        # tree edges: the interior samples of each segment (the checked configurations)
        edge_keys, samples = [], []
        step = m.parameters.interpolation_step_rad
        for k, s in enumerate(m.subspaces):
            for v in np.flatnonzero(s.parent >= 0):
                u = s.parent[v]
                S = segment_samples(s.configuration[u], s.configuration[v] - s.configuration[u], step, interior=True)
                if len(S):
                    edge_keys.append(k * N + v)
                    samples.append(S)
        self.edge_keys = np.array(edge_keys, dtype=np.int64)
        self.sample_q = np.concatenate(samples) if samples else np.zeros((0, 6))
        self.sample_edge = np.repeat(np.arange(len(samples)), [len(S) for S in samples]).astype(np.int64)
        self.sample_centres = self.spheres.centres(self.sample_q).astype(np.float32)
        r = self.spheres.radius.astype(np.float32)
        self.cfg_bounds = sphere_bounds(self.cfg_centres, r)
        self.sample_bounds = sphere_bounds(self.sample_centres, r)
        self.blocked_cfg = np.zeros(self.n_cfg, dtype=bool)
        self.blocked_edge = np.zeros(K * N, dtype=bool)
        self.objects: dict = {}
        self.candidates: dict = {}  # name -> (config keys, edge positions) inside its bounding box

    # -- broad phase ------------------------------------------------------------

    def _candidates(self, obj):
        """Configurations (positions in cfg_keys) and edge samples whose spheres meet the object's box
        (grown by the clearance margin for the configurations)."""
        p, R, h = object_box(obj)
        box = (p, R, h + self.margin)
        r = self.spheres.radius.astype(np.float32)
        cfg = np.flatnonzero(spheres_touch_box(self.cfg_centres, r, box, self.cfg_bounds))
        samples = np.flatnonzero(spheres_touch_box(self.sample_centres, r, (p, R, h), self.sample_bounds))
        return cfg, samples

    # -- exact checks ---------------------------------------------------------------

    def _check_cfg(self, positions) -> np.ndarray:
        if len(positions) == 0:
            return np.zeros(0, dtype=bool)
        return self.model.within_margin_batch(self.cfg_q[positions], self.margin)

    def _colliding_edges(self, samples) -> np.ndarray:
        """Edge positions with a colliding sample among ``samples`` (sorted by edge; stops at an edge's first hit)."""
        hits = []
        if len(samples) == 0:
            return np.zeros(0, dtype=np.int64)
        edges = self.sample_edge[samples]
        starts = np.flatnonzero(np.r_[True, edges[1:] != edges[:-1]])
        for a, b in zip(starts, np.r_[starts[1:], len(samples)]):
            if self.model.first_collision(self.sample_q[samples[a:b]]) >= 0:
                hits.append(edges[a])
        return np.array(hits, dtype=np.int64)

    # -- updates ----------------------------------------------------------------------

    def add(self, obj) -> None:
        self.model.add_dynamic_object(obj)
        self.objects[obj.name] = obj
        cfg, samples = self._candidates(obj)
        self.candidates[obj.name] = (cfg, samples)
        todo = cfg[~self.blocked_cfg[self.cfg_keys[cfg]]]
        self.blocked_cfg[self.cfg_keys[todo[self._check_cfg(todo)]]] = True
        todo = samples[~self.blocked_edge[self.edge_keys[self.sample_edge[samples]]]]
        self.blocked_edge[self.edge_keys[self._colliding_edges(todo)]] = True

    def remove(self, name: str):
        obj = self.model.remove_dynamic_object(name)
        del self.objects[name]
        cfg, samples = self.candidates.pop(name)
        # what this object may have blocked: re-check against the objects that remain
        todo = cfg[self.blocked_cfg[self.cfg_keys[cfg]]]
        still = self._check_cfg(todo) if self.objects else np.zeros(len(todo), bool)
        self.blocked_cfg[self.cfg_keys[todo[~still]]] = False
        edges = np.unique(self.sample_edge[samples])
        edges = edges[self.blocked_edge[self.edge_keys[edges]]]
        if len(edges):
            self.blocked_edge[self.edge_keys[edges]] = False
            if self.objects:  # an edge blocked by another object too stays blocked
                every = np.flatnonzero(np.isin(self.sample_edge, edges))
                self.blocked_edge[self.edge_keys[self._colliding_edges(every)]] = True
        return obj
