"""Collision and clearance queries of a scenario's robot against its scene.

:class:`CollisionModel` builds the scenario's plant and SceneGraph once (a
``pydrake.planning.RobotDiagram``, no simulation) and answers:

- :meth:`~CollisionModel.in_collision` for one arm configuration (SceneGraph
  ``HasCollisions``, robot-robot and robot-scene pairs, with the models'
  collision filter groups), :meth:`~CollisionModel.in_collision_batch` for
  many and :meth:`~CollisionModel.segment_in_collision` for a straight joint
  segment;
- :meth:`~CollisionModel.clearance`, the signed distance (m) from the whole
  robot (arm and gripper) to the scene, optionally including self pairs;
- dynamic objects added, moved or removed at run time
  (:meth:`~CollisionModel.add_dynamic_object`) without rebuilding anything:
  they are registered as anchored geometry in the SceneGraph *contexts*
  (``SceneGraph.RegisterGeometry(context, ...)``), not in the model;
- ``kinematics``, a :class:`~lfdia_drake.robot.kinematics.RobotKinematics` on its
  own context (the same dynamic objects count for its clearance-constrained
  Drake IK).

Configurations are the arm's 6 joint positions (rad); the gripper fingers
stay at the opening set with :meth:`~CollisionModel.set_gripper_opening`.
"""

from __future__ import annotations

import math

import numpy as np

from lfdia_drake.common.errors import InputError, ModelError
from lfdia_drake.robot.kinematics import RobotKinematics
from lfdia_drake.common.rotations import to_rigid_transform
from lfdia_drake.robot.scenario import DynamicObject, Scenario, add_scenario_models, set_default_state, validate_scenario

_CONTEXTS = ("check", "clearance", "kinematics")


def make_shape(obj: DynamicObject):
    """Drake Shape of a dynamic object (sizes in m, see DynamicObject)."""
    from pydrake.geometry import Box, Capsule, Cylinder, Sphere

    s = obj.size
    if obj.shape == "box":
        return Box(*s)
    if obj.shape == "cylinder":
        return Cylinder(s[0], s[1])
    if obj.shape == "capsule":
        return Capsule(s[0], s[1])
    if obj.shape == "sphere":
        return Sphere(s[0])
    raise InputError(f"dynamic object '{obj.name}': unknown shape '{obj.shape}'")


class CollisionModel:
    """Collision checker, clearance query and kinematics for one scenario.

    Parameters
    ----------
    scenario : Scenario
        Robot, scene directives and dynamic objects (enabled ones are added).
    gripper_opening : float, optional
        Finger opening (m) used for all queries; default the scenario's
        ``initial_gripper_opening``.
    """

    def __init__(self, scenario: Scenario, *, gripper_opening: float | None = None):
        from pydrake.geometry import CollisionFilterDeclaration, GeometrySet
        from pydrake.planning import RobotDiagramBuilder

        validate_scenario(scenario, where=f"scenario '{scenario.name}'")
        self.scenario = scenario
        builder = RobotDiagramBuilder(time_step=0.0)
        instances = add_scenario_models(scenario, builder.plant(), builder.parser())
        builder.plant().Finalize()
        set_default_state(scenario, builder.plant(), instances)
        self.diagram = builder.Build()
        self.plant = self.diagram.plant()
        self.scene_graph = self.diagram.scene_graph()
        self.instances = instances
        plant = self.plant
        self._root = {name: self.diagram.CreateDefaultContext() for name in _CONTEXTS}
        self._plant_ctx = {k: plant.GetMyMutableContextFromRoot(c) for k, c in self._root.items()}
        self._sg_ctx = {k: self.scene_graph.GetMyMutableContextFromRoot(c) for k, c in self._root.items()}
        self._query_port = plant.get_geometry_query_input_port()
        # One live QueryObject per context: it reads the context's current
        # state on every query, so it stays valid while the context lives.
        self._query = {k: self._query_port.Eval(c) for k, c in self._plant_ctx.items()}
        self.kinematics = RobotKinematics(
            plant,
            self._plant_ctx["kinematics"],
            robot=instances.robot,
            gripper=instances.gripper,
            workpiece_offset=scenario.workpiece_offset,
        )
        self.arm_position_indices = self.kinematics.arm_position_indices
        self._q = plant.GetDefaultPositions()
        # Robot geometry; robot-robot pairs are filtered in the "clearance"
        # context so that its distance query sees robot-scene pairs only.
        robot_bodies = [plant.get_body(b) for i in self.robot_instances for b in plant.GetBodyIndices(i)]
        robot_ids = [g for b in robot_bodies for g in plant.GetCollisionGeometriesForBody(b)]
        self._robot_ids = robot_ids
        self._robot_geometry = GeometrySet(robot_ids)
        if not robot_ids:
            raise ModelError(f"scenario '{scenario.name}': the robot has no collision geometry")
        self.scene_graph.collision_filter_manager(self._sg_ctx["clearance"]).Apply(
            CollisionFilterDeclaration().ExcludeWithin(self._robot_geometry)
        )
        self._dynamic: dict[str, tuple[DynamicObject, dict]] = {}
        self.set_gripper_opening(
            scenario.initial_gripper_opening if gripper_opening is None else gripper_opening
        )
        for obj in scenario.dynamic_objects:
            if obj.enabled:
                self.add_dynamic_object(obj)

    @property
    def robot_instances(self) -> list:
        """Model instances that move with the arm (robot and gripper)."""
        return [i for i in (self.instances.robot, self.instances.gripper) if i is not None]

    # -- state ------------------------------------------------------------------

    def set_gripper_opening(self, opening: float) -> None:
        """Finger opening (m, 0..0.16) used by every query from now on."""
        g = self.instances.gripper
        if g is None or self.plant.num_positions(g) == 0:
            return
        if not 0.0 <= opening <= 0.16:
            raise InputError(f"gripper opening {opening!r} m outside [0, 0.16]")
        self.plant.SetPositionsInArray(g, np.full(self.plant.num_positions(g), 0.5 * opening), self._q)
        for ctx in self._plant_ctx.values():
            full = self.plant.GetPositions(ctx)
            self.plant.SetPositionsInArray(g, np.full(self.plant.num_positions(g), 0.5 * opening), full)
            self.plant.SetPositions(ctx, full)

    def _set(self, name: str, q):
        self._q[self.arm_position_indices] = q
        self.plant.SetPositions(self._plant_ctx[name], self._q)
        return self._query[name]

    @staticmethod
    def _arm(q) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (6,):
            raise InputError(f"configuration must have shape (6,) (rad); got {q.shape}")
        return q

    # -- collision ----------------------------------------------------------------

    def in_collision(self, q) -> bool:
        """True if the robot at q (6,) rad touches itself or the scene."""
        return self._set("check", self._arm(q)).HasCollisions()

    def in_collision_batch(self, Q) -> np.ndarray:
        """:meth:`in_collision` for each row of Q (n, 6) rad; (n,) bool."""
        Q = np.asarray(Q, dtype=float)
        if Q.ndim != 2 or Q.shape[1] != 6:
            raise InputError(f"configurations must have shape (n, 6) (rad); got {Q.shape}")
        out = np.empty(len(Q), dtype=bool)
        qo, ctx, full, idx = self._query["check"], self._plant_ctx["check"], self._q, self.arm_position_indices
        for i, q in enumerate(Q):
            full[idx] = q
            self.plant.SetPositions(ctx, full)
            out[i] = qo.HasCollisions()
        return out

    def first_collision(self, Q) -> int:
        """Index of the first row of Q (n, 6) rad in collision, -1 if none (stops there)."""
        Q = np.asarray(Q, dtype=float)
        if Q.ndim != 2 or Q.shape[1] != 6:
            raise InputError(f"configurations must have shape (n, 6) (rad); got {Q.shape}")
        qo, ctx, full, idx = self._query["check"], self._plant_ctx["check"], self._q, self.arm_position_indices
        for i, q in enumerate(Q):
            full[idx] = q
            self.plant.SetPositions(ctx, full)
            if qo.HasCollisions():
                return i
        return -1

    def segment_in_collision(self, q_a, q_b, *, step: float = 0.1) -> bool:
        """True if the straight joint segment q_a -> q_b collides anywhere.

        Checked at both ends and at samples no more than ``step`` rad apart
        in any joint (thesis HAP: every 0.1 rad).
        """
        q_a, q_b = self._arm(q_a), self._arm(q_b)
        n = max(1, int(math.ceil(np.max(np.abs(q_b - q_a)) / step)))
        for s in np.linspace(0.0, 1.0, n + 1):
            if self._set("check", q_a + s * (q_b - q_a)).HasCollisions():
                return True
        return False

    def colliding_pairs(self, q) -> list[tuple[str, str]]:
        """Names of geometry pairs in contact or penetration at q (diagnostics)."""
        qo = self._set("check", self._arm(q))
        inspector = qo.inspector()
        return sorted(
            tuple(sorted((inspector.GetName(d.id_A), inspector.GetName(d.id_B))))
            for d in qo.ComputeSignedDistancePairwiseClosestPoints(0.0)
            if d.distance <= 0.0
        )

    # -- clearance -------------------------------------------------------------

    def clearance(self, q, *, max_distance: float = 0.25, include_self: bool = False) -> float:
        """Signed distance (m) from the robot at q (6,) rad to the scene.

        The minimum over robot-scene geometry pairs (and robot-robot pairs
        if ``include_self``); negative means penetration. Returns ``inf``
        when nothing is within ``max_distance`` m.
        """
        qo = self._set("check" if include_self else "clearance", self._arm(q))
        pairs = qo.ComputeSignedDistancePairwiseClosestPoints(max_distance)
        return min((d.distance for d in pairs), default=math.inf)

    def clearance_batch(self, Q, *, max_distance: float = 0.25) -> np.ndarray:
        """:meth:`clearance` (robot-scene pairs) for each row of Q (n, 6) rad; (n,) m.

        ``inf`` where nothing is within ``max_distance`` m: a small horizon
        keeps the query cheap (SceneGraph's broad phase culls the far pairs),
        and values below it are exact.
        """
        Q = np.asarray(Q, dtype=float)
        if Q.ndim != 2 or Q.shape[1] != 6:
            raise InputError(f"configurations must have shape (n, 6) (rad); got {Q.shape}")
        out = np.full(len(Q), math.inf)
        qo, ctx, full = self._query["clearance"], self._plant_ctx["clearance"], self._q
        idx = self.arm_position_indices
        for i, q in enumerate(Q):
            full[idx] = q
            self.plant.SetPositions(ctx, full)
            for d in qo.ComputeSignedDistancePairwiseClosestPoints(max_distance):
                out[i] = min(out[i], d.distance)
        return out

    def within_margin_batch(self, Q, margin: float) -> np.ndarray:
        """(n,) bool: the robot at each row of Q (n, 6) rad touches itself or the scene
        (:meth:`in_collision_batch`) or comes closer than ``margin`` m to the scene
        (robot-scene signed distance, :meth:`clearance_batch`)."""
        hit = self.in_collision_batch(Q)
        rest = np.flatnonzero(~hit)
        if len(rest):
            hit[rest] = self.clearance_batch(np.asarray(Q, dtype=float)[rest], max_distance=margin) < margin
        return hit

    def closest_pairs(self, q, *, max_distance: float = 0.25, include_self: bool = False) -> list:
        """(name_A, name_B, distance m) of pairs within ``max_distance``, nearest first."""
        qo = self._set("check" if include_self else "clearance", self._arm(q))
        ins = qo.inspector()
        pairs = qo.ComputeSignedDistancePairwiseClosestPoints(max_distance)
        return sorted(((ins.GetName(d.id_A), ins.GetName(d.id_B), d.distance) for d in pairs), key=lambda t: t[2])

    # -- dynamic objects ----------------------------------------------------------

    @property
    def dynamic_objects(self) -> list[str]:
        """Names of the dynamic objects currently in the scene."""
        return list(self._dynamic)

    def add_dynamic_object(self, obj: DynamicObject) -> None:
        """Add a primitive object to the scene of every query (no rebuild)."""
        from pydrake.geometry import CollisionFilterDeclaration, GeometryInstance, GeometrySet, ProximityProperties, Role

        if obj.name in self._dynamic:
            raise InputError(f"dynamic object '{obj.name}' is already in the scene")
        scratch = Scenario(name=self.scenario.name, dynamic_objects=[obj])
        validate_scenario(scratch, where="add_dynamic_object")
        shape = make_shape(obj)
        X_WO = to_rigid_transform(obj.position, obj.quaternion)
        ids = {}
        source = self.plant.get_source_id()
        world = self.scene_graph.world_frame_id()
        robot = set(self._robot_ids)
        for key, sg_ctx in self._sg_ctx.items():
            instance = GeometryInstance(X_WO, shape, f"dynamic::{obj.name}")
            instance.set_proximity_properties(ProximityProperties())
            gid = self.scene_graph.RegisterGeometry(sg_ctx, source, world, instance)
            # Only robot-object pairs count: an object resting on the bench
            # or touching the wall is not a collision of the robot.
            inspector = self._query_port.Eval(self._plant_ctx[key]).inspector()
            scene = [g for g in inspector.GetAllGeometryIds(Role.kProximity) if g not in robot and g != gid]
            self.scene_graph.collision_filter_manager(sg_ctx).Apply(
                CollisionFilterDeclaration().ExcludeBetween(GeometrySet([gid]), GeometrySet(scene))
            )
            ids[key] = gid
        self._dynamic[obj.name] = (obj, ids)

    def remove_dynamic_object(self, name: str) -> DynamicObject:
        """Remove a dynamic object by name; returns its description."""
        if name not in self._dynamic:
            raise InputError(f"no dynamic object named '{name}' (present: {', '.join(self._dynamic) or 'none'})")
        obj, ids = self._dynamic.pop(name)
        source = self.plant.get_source_id()
        for key, gid in ids.items():
            self.scene_graph.RemoveGeometry(self._sg_ctx[key], source, gid)
        return obj

    def dynamic_object(self, name: str) -> DynamicObject:
        """The description (pose included) of dynamic object ``name`` as it is in the scene now."""
        if name not in self._dynamic:
            raise InputError(f"no dynamic object named '{name}' (present: {', '.join(self._dynamic) or 'none'})")
        return self._dynamic[name][0]

    def move_dynamic_object(self, name: str, position, quaternion=(1.0, 0.0, 0.0, 0.0)) -> None:
        """Give dynamic object ``name`` a new pose (m; w, x, y, z) in W (nothing to do when it is there)."""
        import dataclasses

        now = self.dynamic_object(name)
        if np.array_equal(np.asarray(now.position, float), np.asarray(position, float)) and \
                np.array_equal(np.asarray(now.quaternion, float), np.asarray(quaternion, float)):
            return
        obj = self.remove_dynamic_object(name)
        self.add_dynamic_object(
            dataclasses.replace(obj, position=[float(x) for x in position], quaternion=[float(x) for x in quaternion])
        )


class CarriedClearance:
    """Exact signed distance (m) of a carried box (the grasped workpiece) to named dynamic objects.

    :class:`CollisionModel` is the arm and the gripper; what they carry is not in it (it touches the
    bench when grasped and the jig when placed, which are no collisions). Here one free box of
    ``size`` (m) and one free body per object of ``objects`` (:class:`DynamicObject`, their shapes)
    live in a plant of their own; :meth:`distance` poses them and asks SceneGraph for the pair's signed
    distances (box objects: :func:`box_box_distance`), so the carried workpiece is checked against moved
    obstacles only.
    """

    def __init__(self, size, objects):
        from pydrake.geometry import Box, ProximityProperties
        from pydrake.math import RigidTransform
        from pydrake.multibody.tree import SpatialInertia
        from pydrake.planning import RobotDiagramBuilder

        builder = RobotDiagramBuilder(time_step=0.0)
        plant = builder.plant()
        inertia = SpatialInertia.SolidBoxWithMass(1.0, 0.1, 0.1, 0.1)
        self._bodies = {}
        for name, shape in [("carried", Box(*[float(v) for v in size])),
                            *((o.name, make_shape(o)) for o in objects)]:
            body = plant.AddRigidBody(f"carried_clearance::{name}", inertia)
            plant.RegisterCollisionGeometry(body, RigidTransform(), shape, name, ProximityProperties())
            self._bodies[name] = body
        plant.Finalize()
        self._diagram = builder.Build()
        self._root = self._diagram.CreateDefaultContext()
        self._plant, self._ctx = plant, plant.GetMyMutableContextFromRoot(self._root)
        self._carried = set(plant.GetCollisionGeometriesForBody(self._bodies["carried"]))
        self.names = [o.name for o in objects]
        self._half = 0.5 * np.asarray(size, float)
        self._boxes = {o.name: 0.5 * np.asarray(o.size, float) for o in objects if o.shape == "box"}
        self._radius = float(np.linalg.norm(self._half))  # bounding spheres' radii (m)
        self._radii = {name: float(np.linalg.norm(h)) for name, h in self._boxes.items()}

    def distance(self, X_WC, poses: dict, *, max_distance: float = 0.5) -> float:
        """Smallest signed distance (m) of the carried box at ``X_WC`` (RigidTransform) to the objects at
        ``poses`` (name -> (p, q)); objects without a pose are left out (inf when none is near). Box objects
        are measured by :func:`box_box_distance` alone (0 when touching or overlapping: no depth), the others
        by SceneGraph; a box whose bounding sphere is further than ``max_distance`` from the carried box's is
        left out as SceneGraph leaves out what is further (the live monitor asks six times a check)."""
        R, p_C = X_WC.rotation().matrix(), X_WC.translation()
        out = math.inf
        for name in self._boxes:
            if name in poses:
                p_B = np.asarray(poses[name][0], float)
                if np.linalg.norm(p_B - p_C) - self._radius - self._radii[name] > max_distance:
                    continue  # a lower bound of the distance beyond max_distance
                X = to_rigid_transform(*poses[name])
                out = min(out, box_box_distance(R, p_C, self._half, X.rotation().matrix(), X.translation(),
                                                self._boxes[name]))
        others = {n: v for n, v in poses.items() if n in self.names and n not in self._boxes}
        return min(out, self._scene_graph_distance(X_WC, others, max_distance)) if others else out

    def _scene_graph_distance(self, X_WC, poses: dict, max_distance: float) -> float:
        far = _far_pose()
        self._plant.SetFreeBodyPose(self._ctx, self._bodies["carried"], X_WC)
        for name in self.names:
            if name in poses:
                p, q = poses[name]
                self._plant.SetFreeBodyPose(self._ctx, self._bodies[name], to_rigid_transform(p, q))
            else:
                self._plant.SetFreeBodyPose(self._ctx, self._bodies[name], far)
        query = self._plant.get_geometry_query_input_port().Eval(self._ctx)
        out = math.inf
        for d in query.ComputeSignedDistancePairwiseClosestPoints(max_distance):
            if (d.id_A in self._carried) == (d.id_B in self._carried):
                continue
            out = min(out, float(d.distance))
        return out


def _far_pose():
    """A pose far from everything (100 m up): an object without a tracked pose takes no part."""
    from pydrake.math import RigidTransform

    return RigidTransform([0.0, 0.0, 100.0])


_CUBE = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
_EDGES = [(i, j) for i in range(8) for j in range(i + 1, 8) if np.sum(_CUBE[i] != _CUBE[j]) == 1]
_EDGE_I, _EDGE_J = (np.array(k) for k in zip(*_EDGES))


def box_box_distance(R_A, p_A, half_A, R_B, p_B, half_B) -> float:
    """Exact distance (m) between two separated boxes (rotations R (3, 3), centres p (3,) m, half sizes (3,)
    m in W); 0 when they touch or overlap.

    For separated convex polytopes the closest points lie on a vertex of one and anywhere on the other, or
    on an edge of each: the minimum of the 16 vertex-to-box distances (a point clamped to the box in its
    frame) and the 144 edge-to-edge segment distances is the distance. (SceneGraph's box-box query
    returned a vertex-to-vertex distance, too large, for a cube turned 45 deg beside a box with parallel
    top faces.)"""
    R_A, R_B = np.asarray(R_A, float), np.asarray(R_B, float)
    p_A, p_B = np.asarray(p_A, float), np.asarray(p_B, float)
    V_A = p_A + (_CUBE * half_A) @ R_A.T
    V_B = p_B + (_CUBE * half_B) @ R_B.T

    def to_box(V, R, p, half):
        local = (V - p) @ R
        return np.linalg.norm(local - np.clip(local, -half, half), axis=1).min()

    best = min(to_box(V_A, R_B, p_B, np.asarray(half_B, float)), to_box(V_B, R_A, p_A, np.asarray(half_A, float)))
    a0, a1, b0, b1 = V_A[_EDGE_I], V_A[_EDGE_J], V_B[_EDGE_I], V_B[_EDGE_J]
    return float(min(best, _segment_distances(a0[:, None], a1[:, None], b0[None], b1[None]).min()))


def _segment_distances(p0, p1, q0, q1) -> np.ndarray:
    """Distances between segments p0-p1 and q0-q1 (broadcast, (..., 3) m): the closest points' parameters
    clamped to [0, 1] (Ericson, Real-Time Collision Detection, 5.1.9)."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e = np.sum(d1 * d1, -1), np.sum(d2 * d2, -1)
    b, c, f = np.sum(d1 * d2, -1), np.sum(d1 * r, -1), np.sum(d2 * r, -1)
    den = a * e - b * b
    s = np.where(den > 1e-18, np.clip((b * f - c * e) / np.where(den > 1e-18, den, 1.0), 0.0, 1.0), 0.0)
    t = (b * s + f) / e
    s = np.where(t < 0.0, np.clip(-c / a, 0.0, 1.0), np.where(t > 1.0, np.clip((b - c) / a, 0.0, 1.0), s))
    t = np.clip(t, 0.0, 1.0)
    return np.linalg.norm(p0 + d1 * s[..., None] - (q0 + d2 * t[..., None]), axis=-1)
