"""Scene geometry of a scenario, for drawing it in the guidance view."""

from __future__ import annotations

from lfdia_drake.robot.scenario import Scenario, add_scenario_models, set_default_state


def scene_geometry(scenario: Scenario) -> list:
    """``(path, shape, X_WG, is_robot)`` of every illustration geometry.

    The scenario's plant is built once (no simulation) at its default
    state; ``is_robot`` marks the arm and gripper geometry, which the
    guidance view hides. Paths are ``model/body/index``.
    """
    from pydrake.geometry import Role
    from pydrake.planning import RobotDiagramBuilder

    builder = RobotDiagramBuilder(time_step=0.0)
    plant = builder.plant()
    instances = add_scenario_models(scenario, plant, builder.parser())
    plant.Finalize()
    set_default_state(scenario, plant, instances)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    scene_graph = diagram.scene_graph()
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    inspector = query.inspector()
    robot = {i for i in (instances.robot, instances.gripper) if i is not None}
    out = []
    for k, g in enumerate(inspector.GetAllGeometryIds(Role.kIllustration)):
        body = plant.GetBodyFromFrameId(inspector.GetFrameId(g))
        model = plant.GetModelInstanceName(body.model_instance()) if body is not None else "world"
        name = f"{model}/{body.name() if body is not None else 'world'}/{k}"
        out.append((name, inspector.GetShape(g), query.GetPoseInWorld(g),
                    body is not None and body.model_instance() in robot))
    return out
