"""The LfD-IA interface in Meshcat: guidance view + operator panel + recording.

:class:`GuiApp` ties together a map (a ``HapMap``, or anything with its
attributes), a pose source,
the :class:`~lfdia_drake.apps.gui.view.GuidanceView`, the
:class:`~lfdia_drake.apps.gui.panel.OperatorPanel` and the series/task
folders. :meth:`GuiApp.step` is one frame: read the panel, act, read the
source, move dynamic objects (map update + redraw), update the view, append
to the recording. :meth:`GuiApp.run` steps at a fixed rate until stopped.

With a :class:`~lfdia_drake.hap.directions.MultiDirectionMap` (a scenario
with ``task_spaces``) each frame first asks
:class:`~lfdia_drake.guidance.directions.DirectionalGuidance` which
direction the device is in (hysteresis) and which branch the device's
history is on, and draws that direction's poses by the branch rule; the
panel names the direction and, for :data:`WARNING_HOLD_S`, warns that the
demonstration just required a configuration change.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from lfdia_drake.apps.gui.actions import OperatorActions
from lfdia_drake.apps.gui.dynamic import MapUpdater
from lfdia_drake.apps.gui.panel import OperatorPanel, next_choice
from lfdia_drake.apps.gui.view import GuidanceView
from lfdia_drake.common.errors import GuidanceError, LfdiaError
from lfdia_drake.guidance.operator import OperatorState, Phase
from lfdia_drake.guidance.recording import DemonstrationRecorder
from lfdia_drake.guidance.store import TaskFolder
from lfdia_drake.guidance.voxels import VoxelMap, VoxelRule
from lfdia_drake.robot.scenario import primary_task_space

#: How long the panel keeps the configuration-change warning, s.
WARNING_HOLD_S = 3.0


def voxel_map_of(hap_map, *, size: float) -> VoxelMap:
    """Voxels of a map with the HapMap attributes (positions, forward_axes, status)."""
    return VoxelMap.from_poses(hap_map.positions, hap_map.forward_axes, hap_map.status, size=size)


class GuiApp(OperatorActions):
    """One operator interface session (see the module docstring).

    Parameters
    ----------
    meshcat : pydrake.geometry.Meshcat
    scenario : Scenario
    hap_map : HapMap-like
        ``positions``, ``forward_axes``, ``status``; ``set_dynamic_object``
        for dynamic updates.
    source : pose source
        ``pose(t)``, ``objects(t)``, ``gripper(t)``.
    data_root : path
        Folder of the series/task folders.
    gains : dict, optional
        Field gains by scenario superquadric name (as ``lfdia reproduce --gains``).
    robot_ip : str, optional
        The UR controller for the Hardware backend; ``rtde_config`` its
        :class:`~lfdia_drake.diagrams.hardware_station.RtdeStationConfig`.
    """

    def __init__(self, meshcat, *, scenario, hap_map, source, data_root, rule: VoxelRule = VoxelRule(),
                 chunk_size: int = 10, show_scene: bool = True, background_updates: bool = True,
                 min_move_m: float = 0.005, gains: dict | None = None, robot_ip: str | None = None,
                 rtde_config=None):
        self.meshcat, self.scenario, self.map, self.source = meshcat, scenario, hap_map, source
        self.data_root = Path(data_root)
        self.chunk_size = chunk_size
        self.gains, self.robot_ip, self.rtde_config = gains, robot_ip, rtde_config
        self.pending_arm_run = None  # (key, Reproduction, folder) verified, awaiting the second press
        self._collision_model = None
        self.task_space = primary_task_space(scenario)
        self.voxels = voxel_map_of(hap_map, size=self.task_space.step)
        self.view = GuidanceView(meshcat, self.voxels, rule)
        self.scene = None
        self.robot = None  # FollowingRobot once shown
        self.robot_shown = False
        self._robot_start = False
        if show_scene:
            from lfdia_drake.apps.gui.scene import SceneModel

            self.scene = SceneModel(scenario)
            self.view.draw_scene(scenario, self.scene)
        self.view.look_at_task_space()
        self.directional = self._directional(hap_map)
        self.guidance = None  # the last GuidanceFrame (several directions)
        self._warning, self._warning_until = "", -1.0
        self.panel = OperatorPanel(meshcat)
        self.state = OperatorState().with_ids(*self.panel.ids())
        self.recorder: DemonstrationRecorder | None = None
        self.relocation = None  # RelocationSliders while relocating
        self.recommendations: dict = {}
        self._record_t0 = 0.0
        self._dynamic = {o.name: o for o in scenario.dynamic_objects}
        self._in_map = {o.name for o in scenario.dynamic_objects if o.enabled}  # the map was built with these
        self.min_move_m = min_move_m
        self.updater = MapUpdater(hap_map) if background_updates else None
        self._t0 = time.monotonic()
        self._now = 0.0
        self.frames = 0
        self.last_stats = None
        self._show_panel()

    def _directional(self, hap_map):
        """DirectionalGuidance for a map of several directions (None for a one-direction map)."""
        if not hasattr(hap_map, "directions"):
            return None
        from lfdia_drake.guidance.directions import JUMP_RAD, DirectionalGuidance

        kin = self.scene.kinematics if self.scene is not None else self.collision_model.kinematics
        maps = getattr(hap_map, "maps", None)  # a jump over the map's eps is a configuration change (Section 3.3)
        jump = maps[0].parameters.eps_rad if maps else JUMP_RAD
        return DirectionalGuidance(hap_map, kin.ik, kin.lower, kin.upper, frame=self.task_space.frame, jump_rad=jump)

    def _show_panel(self) -> None:
        reason = self.view.last.reason_text() if self.view.last is not None else ""
        if self.robot_shown and self.robot is not None and not self._robot_start and not self.robot.following:
            reason = (reason + "; " if reason else "") + "the robot stopped: this motion needs a jump or leaves its reach"
        self.panel.show(self.state, reason, robot_shown=None if self.scene is None else self.robot_shown,
                        notice=self.notice())

    def notice(self) -> str:
        """The panel's last line with several directions: the direction in use and a recent warning."""
        if self.guidance is None:
            return ""
        text = f"direction: {self.guidance.name}"
        if self._now <= self._warning_until:
            text += f"; {self._warning}"
        elif self.guidance.warning and not self.guidance.track.reachable:
            text += f"; {self.guidance.warning}"
        return text

    def reset_history(self) -> None:
        """Forget the device's orientation and branch history (several directions) and any warning."""
        if self.directional is not None:
            self.directional.reset()
        self.guidance, self._warning, self._warning_until = None, "", -1.0

    def _guide(self, t: float, p, q) -> None:
        """Several directions: choose the direction, follow the branch, redraw what the branch cannot reach."""
        g = self.directional.update(p, q)
        self.guidance = g
        if g.status_changed:
            self.voxels = self.voxels.with_status(g.status)
            self.view.set_voxels(self.voxels)
        if g.track.configuration_change:
            self._warning, self._warning_until = g.warning, t + WARNING_HOLD_S

    @property
    def collision_model(self):
        if self._collision_model is None:
            from lfdia_drake.robot.collision import CollisionModel

            self._collision_model = CollisionModel(self.scenario)
        return self._collision_model

    @property
    def folder(self) -> TaskFolder:
        return TaskFolder(self.data_root, self.state.series_id, self.state.task_id)

    # -- one frame ---------------------------------------------------------------
    def step(self, t: float | None = None):
        t = time.monotonic() - self._t0 if t is None else t
        self._now = t
        if self.state.phase not in (Phase.RECORDING, Phase.RELOCATING):
            self.state = self.state.with_ids(*self.panel.ids())
        for event in self.panel.events():
            self.handle(event)
        p, q = self.source.pose(t)
        objects = self.source.objects(t)
        if self.relocation is not None:
            # Fig. 6.7: the voxels seen from the workpiece at its new place, pointing down
            p, q = self.relocation.update(self.view)
        self._move_dynamic(objects)
        if self.directional is not None and self.relocation is None:
            self._guide(t, p, q)
        self.last_stats = self.view.update(p, q)
        if self.robot_shown:
            if self._robot_start:  # (re)start from the IK branch of this pose nearest the home position
                self._start_robot(p, q)
            self.robot.update(p, q)
        if self.recorder is not None:
            self._record(t, p, q, objects)
        self._show_panel()
        self.frames += 1
        return self.last_stats

    def _record(self, t, p, q, objects) -> None:
        """Append a sample; a body the tracker lost in this frame keeps its last pose."""
        poses = {**self._last_poses, **{k: v for k, v in objects.items() if k in self.recorder.bodies}}
        poses["device"] = (p, q)
        self._last_poses = poses
        if all(b in poses for b in self.recorder.bodies):
            self.recorder.append(t - self._record_t0, poses, self.source.gripper(t))

    def _move_dynamic(self, objects: dict) -> None:
        """Tracked dynamic objects that moved: map's dynamic update (in the background), redraw (Section 3.3)."""
        for name, (p, q) in objects.items():
            obj = self._dynamic.get(name)
            if obj is None:
                continue
            self.view.move_dynamic_object(name, p, q)  # the object itself follows at once
            self.view.meshcat.SetProperty(f"/guidance/objects/{name}", "visible", True)
            if (name in self._in_map and np.linalg.norm(np.asarray(obj.position) - p) < self.min_move_m
                    and np.allclose(obj.quaternion, q, atol=1e-3)):
                continue
            obj = dataclasses.replace(obj, position=[float(x) for x in p], quaternion=[float(x) for x in q])
            self._dynamic[name] = obj
            self._in_map.add(name)
            if self.updater is None:
                self.move_object(obj)
            else:
                self.updater.submit(obj)
        self._apply_update(None if self.updater is None else self.updater.poll())

    def _apply_update(self, result) -> None:
        if result is None:
            return
        status, changed, error = result
        if error is not None:
            self.state = dataclasses.replace(self.state, message=f"map update failed: {error}")
        if changed:
            self.voxels = self.voxels.with_status(status if self.directional is None else self.directional.refresh())
            self.view.set_voxels(self.voxels)

    def move_object(self, obj) -> np.ndarray:
        """Move (or add) a dynamic object: update the map, redraw at once; returns changed pose indices.

        Waits for pending background updates first (only one thread updates the map).
        """
        if self.updater is not None:
            while not self.updater.idle():
                self._apply_update(self.updater.poll())
                time.sleep(0.01)
        self._dynamic[obj.name] = obj
        self._in_map.add(obj.name)
        changed = self.map.set_dynamic_object(obj)
        if obj.name not in [o.name for o in self.scenario.dynamic_objects]:
            self.view.draw_dynamic_object(dataclasses.replace(obj, enabled=True))
        self.view.move_dynamic_object(obj.name, obj.position, obj.quaternion)
        self.view.meshcat.SetProperty(f"/guidance/objects/{obj.name}", "visible", True)
        if len(changed):
            status = self.map.status if self.directional is None else self.directional.refresh()
            self.voxels = self.voxels.with_status(status)
            self.view.set_voxels(self.voxels)
        return changed

    # -- operator actions ----------------------------------------------------------
    def handle(self, event) -> None:
        kind, what = event
        if what != "reproduce":  # the second press that moves the arm must follow the verification directly
            self.pending_arm_run = None
        try:
            if kind == "cycle":
                self.state = next_choice(self.state, what)
            elif kind == "toggle":
                self.toggle_robot()
            else:
                getattr(self, f"_do_{what}")()
        except LfdiaError as exc:
            self.state = dataclasses.replace(self.state, message=f"{what}: {exc}")

    def toggle_robot(self) -> None:
        """Show the simulated robot following the device (from a fresh IK branch), or hide it."""
        if self.scene is None:
            raise GuidanceError("the robot needs the scene (show_scene=True)")
        self.robot_shown = not self.robot_shown
        self._robot_start = self.robot_shown
        self.view.set_robot_visible(self.robot_shown)

    def _start_robot(self, p, q) -> None:
        """Start the robot at the IK branch of the device pose (p, q) nearest the scenario's initial position."""
        from lfdia_drake.common.rotations import to_rigid_transform
        from lfdia_drake.robot.motion import choose_branch

        q_ref = np.asarray(self.scenario.initial_position, float)
        if self.directional is not None and self.directional.tracker.q is not None:
            q_ref = self.directional.tracker.q  # the branch the demonstration is on
        branches = self.scene.kinematics.ik(to_rigid_transform(p, q), self.task_space.frame)
        q0 = choose_branch(branches, q_ref)[1] if len(branches) else q_ref
        if self.robot is None:
            from lfdia_drake.apps.gui.robot import FollowingRobot

            self.robot = FollowingRobot(self.meshcat, self.scene, frame=self.task_space.frame, q_initial=q0)
        else:
            self.robot.reset(q0)
        self._robot_start = False

    def press(self, action: str) -> None:
        """Run an action as if its button were clicked (scripts, tests)."""
        if action not in self.state.enabled():
            raise GuidanceError(f"'{action}' is not enabled (enabled: {', '.join(sorted(self.state.enabled()))})")
        self.handle(("action", action))
        self._show_panel()



    # -- loop ----------------------------------------------------------------------
    def run(self, *, rate_hz: float = 30.0, duration_s: float | None = None, should_stop=None) -> None:
        """Step at ``rate_hz`` until ``duration_s`` passes, ``should_stop()`` is true or Ctrl-C."""
        period = 1.0 / rate_hz
        start = time.monotonic()
        k = 0
        try:
            while duration_s is None or time.monotonic() - start < duration_s:
                if should_stop is not None and should_stop():
                    break
                self.step()
                k += 1
                time.sleep(max(0.0, start + k * period - time.monotonic()))
        finally:
            self.close()

    def close(self) -> None:
        if self.updater is not None:
            self.updater.close()
            self.updater = None
        if self.recorder is not None:
            self.recorder.close()
            self.recorder = None
