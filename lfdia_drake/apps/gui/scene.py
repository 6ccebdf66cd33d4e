"""Scene geometry of a scenario, for drawing it in the guidance view."""

from __future__ import annotations

import numpy as np

from lfdia_drake.robot.scenario import Scenario, add_scenario_models, set_default_state


class SceneModel:
    """The scenario's plant (no simulation) and its illustration geometry.

    ``geometries`` lists ``(path, shape, X_WG, is_robot)`` at the default
    state; :meth:`robot_poses` gives the robot's geometry poses at arm
    configuration q. Paths are ``model/body/index``.
    """

    def __init__(self, scenario: Scenario):
        from pydrake.geometry import Role
        from pydrake.planning import RobotDiagramBuilder

        from lfdia_drake.robot.kinematics import RobotKinematics

        builder = RobotDiagramBuilder(time_step=0.0)
        plant = builder.plant()
        self.instances = add_scenario_models(scenario, plant, builder.parser())
        plant.Finalize()
        set_default_state(scenario, plant, self.instances)
        self.diagram = builder.Build()
        self.plant = plant
        self.context = self.diagram.CreateDefaultContext()
        self.plant_context = plant.GetMyMutableContextFromRoot(self.context)
        scene_graph = self.diagram.scene_graph()
        self._query_port = scene_graph.get_query_output_port()
        self._sg_context = scene_graph.GetMyContextFromRoot(self.context)
        query = self._query_port.Eval(self._sg_context)
        inspector = query.inspector()
        robot = {i for i in (self.instances.robot, self.instances.gripper) if i is not None}
        self.geometries, self._robot_ids = [], []
        for k, g in enumerate(inspector.GetAllGeometryIds(Role.kIllustration)):
            body = plant.GetBodyFromFrameId(inspector.GetFrameId(g))
            model = plant.GetModelInstanceName(body.model_instance()) if body is not None else "world"
            name = f"{model}/{body.name() if body is not None else 'world'}/{k}"
            is_robot = body is not None and body.model_instance() in robot
            self.geometries.append((name, inspector.GetShape(g), query.GetPoseInWorld(g), is_robot))
            if is_robot:
                self._robot_ids.append((name, g))
        self.kinematics = RobotKinematics(plant, self.plant_context, robot=self.instances.robot,
                                          gripper=self.instances.gripper, workpiece_offset=scenario.workpiece_offset)

    def robot_poses(self, q) -> list:
        """``(path, X_WG)`` of every robot geometry at arm positions q (6,) rad."""
        self.kinematics.set_positions(np.asarray(q, float))
        query = self._query_port.Eval(self._sg_context)
        return [(name, query.GetPoseInWorld(g)) for name, g in self._robot_ids]


def scene_geometry(scenario: Scenario) -> list:
    """``(path, shape, X_WG, is_robot)`` of every illustration geometry at the default state."""
    return SceneModel(scenario).geometries
