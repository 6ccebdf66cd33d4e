"""An optional simulated robot following the device (thesis Section 3.4: hidden by default).

The device pose (in the map's tool frame) goes through the project's
:class:`lfdia_drake.systems.motion_generator.MotionGenerator` (closed-form IK, the branch
nearest to the last command, no jump larger than ``MAX_JOINT_STEP_RAD``);
the resulting configuration poses the robot's geometry in the view. Where
the device asks for a jump (a configuration change) or leaves the reach,
the generator holds its last command and reports status 0: the robot stops
following, which is what the red voxels warn about.
"""

from __future__ import annotations

import numpy as np

from lfdia_drake.common.rotations import to_rigid_transform

ROBOT = "/guidance/robot"


class FollowingRobot:
    """Drives the hidden robot of the guidance view from device poses.

    Parameters
    ----------
    meshcat : Meshcat
    scene : SceneModel
        The scenario's plant; its robot geometry is under ``/guidance/robot``.
    frame : str
        Tool frame that follows the device ("flange", "tcp", "workpiece").
    q_initial : (6,) rad
        Starting configuration.
    """

    def __init__(self, meshcat, scene, *, frame: str, q_initial):
        from lfdia_drake.systems.motion_generator import MotionGenerator

        self.meshcat, self.scene = meshcat, scene
        self.generator = MotionGenerator(scene.kinematics, q_initial=q_initial, frame=frame, period=1.0 / 30.0)
        self.context = self.generator.CreateDefaultContext()
        self.following = True
        self.q = np.asarray(q_initial, float)
        self._draw()

    def update(self, p_WD, q_WD) -> np.ndarray:
        """One motion-generator step towards the device pose; returns the joint command (6,) rad."""
        self.generator.get_input_port(0).FixValue(self.context, to_rigid_transform(p_WD, q_WD))
        self.generator.ExecuteForcedEvents(self.context)
        self.q = self.generator.GetOutputPort("position").Eval(self.context).copy()
        self.following = bool(self.generator.GetOutputPort("status").Eval(self.context)[0] > 0.5)
        self._draw()
        return self.q

    def reset(self, q) -> None:
        """Start following again from configuration q (after the robot stopped)."""
        self.generator.set_initial_position(self.context, q)
        self.q = np.asarray(q, float)
        self.following = True
        self._draw()

    def _draw(self) -> None:
        for path, X_WG in self.scene.robot_poses(self.q):
            self.meshcat.SetTransform(f"{ROBOT}/{path}", X_WG)
