"""The optional simulated robot following the device through the MotionGenerator system."""

import numpy as np

from lfdia_drake.common.rotations import from_rigid_transform
from lfdia_drake.robot.scenario import load_builtin_scenario

from .gui_fixtures import FixedSource, HandMap, guarded_meshcat


def test_robot_follows_the_device_and_stops_where_it_cannot(tmp_path):
    from lfdia_drake.apps.gui.app import GuiApp

    scenario = load_builtin_scenario("chapter3_wall")
    device = FixedSource([0.0, -0.5, 0.3], [0.0, 1.0, 0.0, 0.0])
    with guarded_meshcat("127.0.0.36") as (_, _, controls):
        _follow_and_stop(GuiApp(controls, scenario=scenario, source=device, data_root=tmp_path,
                                hap_map=HandMap(scenario.task_space, lambda p, z: np.zeros(len(p), int))), device)


def _follow_and_stop(app, device):
    app.step()
    assert "Show robot" in app.panel.labels()
    app.handle(("toggle", "robot"))
    app.step()
    assert app.robot_shown and "Hide robot" in app.panel.labels()
    kin = app.scene.kinematics
    for k in range(10):  # a short straight move: the tool flange stays on the device pose
        device.p = np.array([0.0 + 0.01 * k, -0.5, 0.3])
        app.step()
        assert app.robot.following
        p, q = from_rigid_transform(kin.fk(app.robot.q, "flange"))
        np.testing.assert_allclose(p, device.p, atol=1e-9)
        assert abs(abs(np.dot(q, device.q)) - 1.0) < 1e-9
    held = app.robot.q.copy()
    device.p = np.array([2.0, 2.0, 0.3])  # out of reach: the generator holds and reports it
    app.step()
    assert not app.robot.following
    np.testing.assert_array_equal(app.robot.q, held)
    assert any("the robot stopped" in label for label in app.panel.labels())
    device.p = np.array([0.05, -0.5, 0.3])
    app.handle(("toggle", "robot"))
    app.handle(("toggle", "robot"))  # showing it again restarts from a fresh branch
    app.step()
    assert app.robot.following
    app.close()
