"""``lfdia ur-sim``: a simulated UR e-Series controller that the unmodified ur_rtde client talks to.

It serves, on one loopback address, the ports ``ur_rtde`` uses (RTDE 30004,
dashboard 29999, script 30003; ur_rtde hard-codes them, so parallel
stand-ins use distinct addresses 127.0.0.x), interprets ur_rtde's control
script protocol (:class:`~lfdia_drake.hardware.ur_controller.UrControllerModel`)
and steps the simulated station (:func:`MakeStation`) in real time, one
controller cycle per 2 ms: the controller's joint reference drives the
station's ``ur5e.position`` input, the plant's measured joints are what
the RTDE outputs report, and a gripper wired to a tool digital output
drives ``gripper.command``. Collision detection raises a protective stop,
as a real controller's would: an arm link penetrating the scene (by more
than 0.2 mm), or a joint blocked -- lagging its reference by more than
0.05 rad and not moving toward it (slower than 0.05 rad/s) for 0.1 s (the
gripper's fingers pressing on the bench, say).

Test hooks, sent as dashboard lines (not part of UR's protocol):
``lfdia protective stop``, ``lfdia emergency stop``, ``lfdia release
emergency stop``, ``lfdia stall SECONDS``, ``lfdia drop clients``,
``lfdia unplug SECONDS`` (RTDE and script connections dropped and refused: a link down),
``lfdia state`` (JSON), ``lfdia targets`` (JSON).

With ``workpiece=WorkpieceSetup(...)`` (``lfdia ur-sim --task TASK.json``)
the station simulates the dice and the jig, and the grasp weld switches
from the measured finger opening as in the closed-loop Diagram
(:class:`~lfdia_drake.diagrams.grasp.GraspLatch`); ``lfdia state``
reports where the dice is and how far from its place in the jig.
"""

from __future__ import annotations

import dataclasses
import json
import socket
import sys
import threading
import time

import numpy as np

from lfdia_drake.common.errors import HardwareError, InputError
from lfdia_drake.hardware.gripper import DigitalOutputMapping
from lfdia_drake.hardware.realtime import realtime_target, realtime_thread
from lfdia_drake.hardware.safety import JointLimits
from lfdia_drake.hardware.ur_controller import SERVOJ, UrControllerModel
from lfdia_drake.hardware.ur_dashboard import DashboardState
from lfdia_drake.hardware.ur_outputs import output_values, pose_vector, ur5e_flange_pose
from lfdia_drake.apps.ur_sim_servers import (UR_PORTS, RtdeConnection, accept_loop, listen, serve_dashboard,
                                             serve_script)

MAX_CATCH_UP = 25  # cycles (50 ms) a late tick may catch up before the clock is reset
#: SCHED_FIFO priority of the controller cycle (``lfdia ur-sim``'s default: a controller's own loop is real-time);
#: the socket threads run one below it, above every ordinary process, so that none of them is preempted while it
#: holds the GIL the cycle waits for. Below the client's sender process (its default 90): on one machine a
#: sender's short send preempts a stand-in step on its core (the step moves to the other core), never the reverse
DEFAULT_REALTIME_PRIORITY = 80
#: the interpreter's switch interval while the stand-in runs real-time (s): a socket thread holding the GIL (a
#: dashboard reply, say) yields it to a waiting cycle within this time (Python's default, 5 ms, is 2.5 cycles)
SWITCH_INTERVAL_S = 0.0005
PENETRATION_STOP_M = 0.0002
COLLISION_CHECK_EVERY = 10  # ticks
FORCES_EVERY = 5  # ticks: joint torques and the tool's wrench at 100 Hz
GRASP_CHECK_EVERY = 5  # ticks: the grasp weld switches within 10 ms of the fingers closing or opening
CLEARANCE_PERIOD_S = 0.05  # the arm's (and the carried dice's) clearance in the plant every 50 ms of its clock
#: a joint that lags its reference by more than this for BLOCKED_S is blocked: a collision (rad, s)
BLOCKED_DEVIATION_RAD, BLOCKED_S = 0.05, 0.1
BLOCKED_SPEED_RAD_S = 0.05  # ... while moving toward it slower than this


#: the stand-in ran late for a client's run when its clock stood still this long (s; the issue's largest gap at the
#: controller) or more than this fraction of its cycles started a period late (the issue's missed-send target)
LATE_LAG_S, LATE_FRACTION = 0.02, 0.005


def stand_in_late(program: dict) -> str | None:
    """One line saying that the stand-in ran late during a client's run (``timing()['program']``), or None."""
    cycles, late, lag = program.get("cycles", 0), program.get("late_cycles", 0), program.get("worst_lag_s", 0.0)
    if lag < LATE_LAG_S and late <= LATE_FRACTION * max(cycles, 1):
        return None
    return (f"controller: the stand-in ran late, {late} of {cycles} cycles started late and its clock stood "
            f"still up to {1e3 * lag:.0f} ms (lfdia ur-sim fell behind the wall clock; timing stops and missed "
            "sends of this run are the stand-in's, not the client's)")


def _dh_fk(q):
    return ur5e_flange_pose(q)


def _dh_ik(p, R, q_near):
    from lfdia_drake.robot.kinematics import closed_form_ik
    from lfdia_drake.robot.motion import choose_branch

    X = np.eye(4)
    X[:3, :3], X[:3, 3] = R, p
    branches = closed_form_ik(X)
    if len(branches) == 0:
        return None
    return choose_branch(branches, np.asarray(q_near, float))[1]


#: Longest stall or unplug of the test hooks, s.
MAX_HOOK_S = 3600.0


def _hook_seconds(words):
    """The seconds of ``lfdia stall S`` / ``lfdia unplug S``, or the error line to answer."""
    try:
        seconds = float(words[1]) if len(words) == 2 else None
    except ValueError:
        seconds = None
    if seconds is None or not 0.0 <= seconds <= MAX_HOOK_S:
        got = " ".join(words[1:]) or "nothing"
        return f"error: lfdia {words[0]} needs seconds, a number in [0, {MAX_HOOK_S:g}] (MAX_HOOK_S); got '{got}'"
    return seconds


class UrSim:
    """The stand-in controller: ``start()``, then serve until ``close()`` (also a context manager).

    ``plant_time_step`` (s): the station plant's step; default the
    controller period (one plant step per 2 ms cycle). ``realtime_priority``:
    run the controller cycles under ``SCHED_FIFO`` at that priority and the
    socket threads one below (a controller's own loop is real-time; see
    :mod:`lfdia_drake.hardware.realtime`; ``lfdia ur-sim`` passes
    :data:`DEFAULT_REALTIME_PRIORITY` unless ``--no-realtime``). Refused
    (no privilege), the stand-in runs unprioritised with one warning;
    ``realtime_applied`` says which. Either way it reports honestly when it
    ran late (:meth:`timing`): its cycles that started a period or more
    after their slot, and the longest such lag (its RTDE clock stood still
    that long), in all and since the last control script started.

    TCP poses are the flange in the arm's base frame (UR DH frame 0), as a UR
    controller with a zero TCP offset reports them.

    ``moves`` (:class:`~lfdia_drake.apps.ur_sim_tracking.Move` list) move
    scenario obstacles on a schedule at ``move_speed`` m/s; ``publisher``
    (a :class:`~lfdia_drake.apps.ur_sim_tracking.TrackingPublisher`) gets
    every tracked pose each 20 ms (:mod:`lfdia_drake.apps.ur_sim_tracking`).
    """

    def __init__(self, scenario, *, host: str = "127.0.0.1", ports=None, period: float = 0.002,
                 gripper: DigitalOutputMapping | None = None, collision_stop: bool = True, workpiece=None,
                 plant_time_step: float | None = None, realtime_priority: int | None = None, log=None,
                 moves=(), move_speed: float = 0.1, publisher=None, move_from: str = "start", follower=None):
        from pydrake.systems.analysis import Simulator

        from lfdia_drake.diagrams.grasp import GraspLatch, workpiece_body
        from lfdia_drake.diagrams.station import MakeStation, station_plant

        self.host, self.ports, self.period = host, dict(ports or UR_PORTS), period
        self.realtime_priority = realtime_priority
        self.gripper = gripper or DigitalOutputMapping(open_opening_m=scenario.initial_gripper_opening)
        self._log = log
        # one plant step per controller cycle by default: the stand-in must keep up with the wall clock
        # on a shared machine, and the arm follows its joint reference either way
        step = period if plant_time_step is None else plant_time_step
        enabled = {o.name for o in scenario.dynamic_objects if o.enabled}
        # what an external tracker may move (--obstacles-from): every enabled dynamic object
        movable = sorted(enabled if follower is not None else {m.name for m in moves} & enabled)
        self.station = MakeStation(dataclasses.replace(scenario, plant_time_step=step), workpiece=workpiece,
                                   movable=movable)
        self.workpiece = workpiece
        self.simulator = Simulator(self.station)
        self.context = self.simulator.get_mutable_context()
        self.plant = station_plant(self.station)
        self.plant_context = self.plant.GetMyContextFromRoot(self.context)
        self.plant_context_mutable = self.plant.GetMyMutableContextFromRoot(self.context)
        self._q_port = self.station.GetInputPort("ur5e.position")
        self._g_port = self.station.GetInputPort("gripper.command")
        # looked up once: by name it costs a string search every 2 ms cycle
        self._q_out = self.station.GetOutputPort("ur5e.position_measured")
        self._qd_out = self.station.GetOutputPort("ur5e.velocity_estimated")
        q0 = np.asarray(scenario.initial_position, float)
        self.controller = UrControllerModel(q0, limits=JointLimits(), dt=period, fk=_dh_fk, ik=_dh_ik)
        self.dashboard = DashboardState()
        self.lock = threading.RLock()
        self.stop_event = threading.Event()
        self.rtde_connections: list[RtdeConnection] = []
        self.script_owner = None
        self.stall_until = 0.0
        self.unplugged_until = 0.0
        self.collision_stop = collision_stop
        self._blocked_s, self._hold = 0.0, False
        self.ticks, self.late_ticks, self.worst_cost_s = 0, 0, 0.0
        self.worst_lag_s, self.realtime_applied = 0.0, False
        self._program = {"count": 0, "late_cycles": 0, "worst_lag_s": 0.0, "cycles": 0}
        self._threads, self._sockets = [], []
        self._switch_interval = None  # the interpreter's, while the stand-in runs real-time
        self._prev = None
        self._q_port.FixValue(self.context, q0)
        self._g_port.FixValue(self.context, [self.gripper.opening_for(0)])
        self.simulator.Initialize()
        self.latch, self._dice = None, None
        if workpiece is not None:
            self.latch, self._dice = GraspLatch(self.station, workpiece), workpiece_body(self.station)
            self.latch.set_active(self.context, False)
        self._arm = self.plant.GetModelInstanceByName(scenario.robot)
        self._torque_port = self.plant.get_net_actuation_output_port(self._arm)
        self._reaction_port = self.plant.get_reaction_forces_output_port()
        self._tool_weld, self._last_forces = self._tool_weld_joint(), None
        self._base_frame = self.plant.GetFrameByName("base_link", self._arm)
        self._arm_geometries = self._arm_geometry_ids(scenario)
        self._baseline_pairs = self._penetrating_pairs(0.0) if collision_stop else set()
        self._setup_tracking(scenario, moves, move_speed, publisher, move_from, follower)
        from lfdia_drake.apps.ur_sim_tracking import PlantClearance

        self.clearance = PlantClearance(self.plant, self._arm_bodies(scenario), self._dice,
                                        set(self._plant_obstacles.bodies) | set(self._static_obstacles(scenario)),
                                        period_s=CLEARANCE_PERIOD_S)
        self.values = self._step(advance=False)

    def _setup_tracking(self, scenario, moves, move_speed, publisher, move_from, follower) -> None:
        from lfdia_drake.apps.ur_sim_tracking import ObstacleSchedule, PlantObstacles, obstacle_poses

        if move_from not in ("start", "servo"):
            raise InputError(f"--move-from {move_from!r}: expected start or servo")
        self._obstacles = obstacle_poses(scenario)
        self.schedule = ObstacleSchedule(list(moves), self._obstacles, speed=move_speed)
        self.move_from, self.servo_t0 = move_from, None
        self.follower = follower  # an ObstacleFollower: the plant's obstacles where an outside tracker says
        names = self._obstacles if follower is not None else self.schedule.segments
        self._plant_obstacles = PlantObstacles(self.plant, [n for n in names
                                                            if self.plant.HasModelInstanceNamed(f"dynamic::{n}")])
        self._next_publish = 0.0
        self.publisher = publisher

    def _arm_bodies(self, scenario) -> list:
        """The arm's and the gripper's bodies (what the plant-measured clearance is of)."""
        out = []
        for name in (scenario.robot, "rg6"):
            if self.plant.HasModelInstanceNamed(name):
                out += [self.plant.get_body(i) for i in self.plant.GetBodyIndices(self.plant.GetModelInstanceByName(name))]
        return out

    def _static_obstacles(self, scenario) -> list:
        return [o.name for o in scenario.dynamic_objects if o.enabled and self.plant.HasModelInstanceNamed(
            f"dynamic::{o.name}")]

    def _schedule_time(self, t: float) -> float:
        """The --move schedule's clock: the stand-in's, or (--move-from servo) from the first servoJ on."""
        if self.move_from == "start":
            return t
        self._note_servo_start()
        return -1.0 if self.servo_t0 is None else t - self.servo_t0

    def _note_servo_start(self) -> None:
        """``servo_t0``: the controller time of the first servoJ target (the live run's start), once there is one."""
        if self.servo_t0 is None and self.controller.received_targets:
            self.servo_t0 = next((tt for tt, cmd, _ in self.controller.received_targets if cmd == SERVOJ), None)

    def obstacle_pose(self, name: str, t: float) -> tuple:
        """Where obstacle ``name`` is at stand-in time ``t``: the outside tracker's pose, else the schedule's."""
        if self.follower is not None and name in self.follower.poses:
            return self.follower.poses[name]
        return self.schedule.pose(name, self._schedule_time(t))

    def tracked_poses(self) -> dict:
        """name -> (p, q) in W: the dice and the jig (when simulated), every obstacle where it is now."""
        poses = {name: self.obstacle_pose(name, self.controller.t) for name in self._obstacles}
        if self._dice is not None:
            from lfdia_drake.common.rotations import from_rigid_transform

            poses["workpiece"] = from_rigid_transform(self.plant.EvalBodyPoseInWorld(self.plant_context, self._dice))
            poses["assembly_point"] = from_rigid_transform(self.workpiece.X_WAssembly)
        return poses

    def _track(self) -> None:
        """Scheduled obstacle moves into the plant; the tracked poses out every 20 ms."""
        from lfdia_drake.apps.ur_sim_tracking import PUBLISH_PERIOD_S

        t = self.controller.t
        if self.follower is not None:
            self.follower.poll()
        for name in self._plant_obstacles.bodies:
            self._plant_obstacles.move(self.plant_context_mutable, name, *self.obstacle_pose(name, t))
        if self.clearance.due(t):  # by the controller's clock: a starved stand-in's steps cover several cycles
            self._note_servo_start()
            self.clearance.sample(self.plant_context, t, grasped=self.latch is not None and
                                  self.latch.active(self.context), since=self.servo_t0)
        if self.publisher is not None and t + 1e-9 >= self._next_publish:
            self.publisher.publish(self.tracked_poses(), t)
            self._next_publish = t + PUBLISH_PERIOD_S

    # ----- lifecycle -----------------------------------------------------------------------
    def start(self) -> "UrSim":
        handlers = {"rtde": self._serve_rtde, "dashboard": lambda c: serve_dashboard(self, c),
                    "script": lambda c: serve_script(self, c)}
        try:
            for name, port in self.ports.items():
                self._sockets.append((name, listen(self.host, port)))
        except HardwareError:
            for _, s in self._sockets:
                s.close()
            raise
        p = self.realtime_priority
        # asked once here (one warning when refused); every thread then sets its own policy when it starts (a
        # thread does not inherit SCHED_FIFO with reset-on-fork): the socket threads one below the cycle, so that
        # none of them is preempted by an ordinary process while it holds the GIL or the lock the cycle waits for
        with realtime_thread(None if p is None else self.socket_priority,
                             what="the stand-in's controller cycle (it may run late under load)") as applied:
            self.realtime_applied = applied
        if applied:
            self._switch_interval = sys.getswitchinterval()
            sys.setswitchinterval(SWITCH_INTERVAL_S)
        for name, sock in self._sockets:
            # the dashboard stays reachable while unplugged: the test hooks use it
            refuse = None if name == "dashboard" else self._unplugged
            self._spawn(accept_loop, sock, self.realtime_target(handlers[name]), self.stop_event, name, refuse)
        self._spawn(self._tick_loop, priority=p)
        return self

    @property
    def socket_priority(self) -> int | None:
        """The socket threads' SCHED_FIFO priority, one below the cycle's (None: not real-time)."""
        return None if self.realtime_priority is None else max(self.realtime_priority - 1, 1)

    def realtime_target(self, target, priority: int | None = None):
        """``target`` as the body of a stand-in thread: under SCHED_FIFO ``priority`` (default the socket threads')
        when the stand-in is real-time, unchanged otherwise."""
        if not self.realtime_applied:
            return target
        return realtime_target(self.socket_priority if priority is None else priority, target,
                               what="a thread of the stand-in")

    def _spawn(self, target, *args, priority: int | None = None) -> None:
        t = threading.Thread(target=self.realtime_target(target, priority), args=args, daemon=True)
        t.start()
        self._threads.append(t)

    def close(self) -> None:
        self.stop_event.set()
        for conn in list(self.rtde_connections):
            conn.close()
        for t in self._threads:
            t.join(timeout=2.0)
        if self._switch_interval is not None:
            sys.setswitchinterval(self._switch_interval)
            self._switch_interval = None

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.close()

    def _unplugged(self) -> bool:
        return time.perf_counter() < self.unplugged_until

    def log(self, text: str) -> None:
        if self._log is not None:
            self._log(text)

    @property
    def address(self) -> str:
        return f"{self.host} (RTDE {self.ports['rtde']}, dashboard {self.ports['dashboard']}, " \
               f"script {self.ports['script']})"

    # ----- connections ---------------------------------------------------------------------
    def _serve_rtde(self, conn) -> None:
        rtde = RtdeConnection(self, conn)
        with self.lock:
            self.rtde_connections.append(rtde)
        rtde.serve()

    def rtde_closed(self, rtde: RtdeConnection) -> None:
        with self.lock:
            if rtde in self.rtde_connections:
                self.rtde_connections.remove(rtde)
            if rtde.claims_commands:
                self.controller.stop_program("RTDE connection of the control client closed")

    def inputs_in_use(self, rtde: RtdeConnection) -> set:
        """Input variables written by the recipes of the other open RTDE clients (a controller answers
        ``IN_USE`` for them and refuses the recipe)."""
        with self.lock:
            others = [c for c in self.rtde_connections if c is not rtde and not c.closed]
        return set().union(*(c.input_names() for c in others)) if others else set()

    # ----- the controller cycle ------------------------------------------------------------
    def _tick_loop(self) -> None:
        self._cycles()

    def _note_late(self, lag: float, cycles: int) -> None:
        """A cycle that started ``lag`` s after its slot, ``cycles`` owed ones with it: counted, overall and for
        the running control script (its RTDE clock stood still about that long)."""
        c, prog = self.controller, self._program
        if prog["count"] != c.programs_started:  # a new control script: a new client run
            prog.update(count=c.programs_started, late_cycles=0, worst_lag_s=0.0, cycles=0)
        prog["cycles"] += cycles
        self.late_ticks += cycles - 1  # the owed cycles: run now, each after its slot
        prog["late_cycles"] += cycles - 1
        self.worst_lag_s = max(self.worst_lag_s, lag)
        prog["worst_lag_s"] = max(prog["worst_lag_s"], lag)

    def timing(self) -> dict:
        """How the stand-in kept time: real-time or not, cycles late and the longest lag (s), overall and since
        the last control script started (``program``: what a client's run saw)."""
        prog = self._program
        if prog["count"] != self.controller.programs_started:
            prog = {"count": self.controller.programs_started, "late_cycles": 0, "worst_lag_s": 0.0, "cycles": 0}
        return {"realtime_priority": self.realtime_priority if self.realtime_applied else None,
                "steps": self.ticks, "late_cycles": self.late_ticks, "worst_lag_s": self.worst_lag_s,
                "program": {k: prog[k] for k in ("cycles", "late_cycles", "worst_lag_s")}}

    def _cycles(self) -> None:
        """One controller cycle per period of wall-clock time; a late tick catches up.

        When the plant step took longer than a period (a loaded machine), the
        controller model still runs every cycle it owes (it is cheap) and the
        plant advances to the same time in one call, so the RTDE timestamp
        stays on the wall clock; more than 50 ms behind, the clock is reset
        and the loss counted in ``late_ticks``.
        """
        start = time.perf_counter()
        done = 0
        while not self.stop_event.is_set():
            now = time.perf_counter()
            if now < self.stall_until:
                time.sleep(min(self.stall_until - now, 0.01))
                start, done = time.perf_counter() - done * self.period, done
                continue
            due = int((now - start) / self.period) + 1 - done
            if due >= 1:
                self._note_late(now - (start + done * self.period), due)
            if due > MAX_CATCH_UP:
                start, due = now - done * self.period, 1
            if due >= 1:
                for conn in list(self.rtde_connections):
                    conn.poll()
                with self.lock:
                    values = self._step(cycles=due)
                    connections = list(self.rtde_connections)
                self.values = values
                for conn in connections:
                    conn.send_outputs(values, self.controller.t)
                done += due
                self.worst_cost_s = max(self.worst_cost_s, time.perf_counter() - now)
            delay = start + done * self.period - time.perf_counter()
            if delay > 0:
                time.sleep(delay)

    def _step(self, *, advance: bool = True, cycles: int = 1) -> dict:
        c = self.controller
        if advance:
            for _ in range(cycles):
                q_ref = c.step()
            self._q_port.FixValue(self.context, q_ref)
            self._g_port.FixValue(self.context, [self.gripper.opening_for(c.digital_out)])
            self.simulator.AdvanceTo(c.t)
            self.ticks += 1
            self._track()
            if self.latch is not None and self.ticks % GRASP_CHECK_EVERY == 0:
                self.latch.update(self.context)
            if self.collision_stop and self.ticks % COLLISION_CHECK_EVERY == 0:
                new = self._penetrating_pairs(PENETRATION_STOP_M) - self._baseline_pairs
                if new:
                    c.trigger_protective_stop(f"collision of {sorted(new)[0]}")
                    self._hold = True
        q = self._q_out.Eval(self.context).copy()
        qd = self._qd_out.Eval(self.context).copy()
        if advance and self.collision_stop:
            self._check_blocked(q, qd, cycles)
        if self._hold:  # after a collision the arm holds where it is, not where it was going
            c.q_ref, c.v_ref, c.motion, self._hold = q.copy(), np.zeros(6), None, False
        p, R = _dh_fk(q)
        pose = pose_vector(p, R)
        if self._prev is None:
            qdd, speed = np.zeros(6), np.zeros(6)
        else:
            qd_prev, p_prev = self._prev
            qdd = (qd - qd_prev) / (self.period * cycles)
            speed = np.concatenate([(p - p_prev) / (self.period * cycles), np.zeros(3)])
        self._prev = (qd, p)
        tp, tR = _dh_fk(c.q_ref)
        return output_values(c, self.dashboard, timestamp=c.t, q=q, qd=qd, qdd=qdd, tcp_pose=pose,
                             tcp_speed=speed, target_tcp_pose=pose_vector(tp, tR),
                             **self._forces(advance))

    # ----- forces from the plant -----------------------------------------------------------
    def _tool_weld_joint(self):
        """The weld of the tool (the gripper) to the arm's last link, or None without a tool."""
        last = self.plant.GetBodyByName("wrist_3_link", self._arm) if self.plant.HasBodyNamed(
            "wrist_3_link", self._arm) else None
        for i in self.plant.GetJointIndices(self.plant.GetModelInstanceByName("rg6")) \
                if self.plant.HasModelInstanceNamed("rg6") else []:
            joint = self.plant.get_joint(i)
            if last is not None and joint.parent_body().index() == last.index() and joint.num_velocities() == 0:
                return joint
        return None

    def _forces(self, advance: bool) -> dict:
        """Joint torques and tool wrench from the plant, recomputed every FORCES_EVERY ticks: evaluating them
        after a step costs the plant a second discrete solve (0.1 and 0.25 ms, a cycle is about 0.7 ms)."""
        if not advance or self.ticks % FORCES_EVERY == 0 or self._last_forces is None:
            self._last_forces = {"joint_torques": self._torque_port.Eval(self.plant_context).copy(),
                                 "tcp_wrench": self._tool_wrench()}
        return self._last_forces

    def _tool_wrench(self) -> np.ndarray:
        """[F, M] (N, N m) the tool exerts on the flange, about the flange origin, in the base frame:
        the reaction at the tool's weld, what a flange force/torque sensor measures (no payload
        compensation; the stand-in reports payload 0). Zero without a tool."""
        if self._tool_weld is None:
            return np.zeros(6)
        F_CJc = self._reaction_port.Eval(self.plant_context)[int(self._tool_weld.index())]
        X_WJc = self._tool_weld.frame_on_child().CalcPoseInWorld(self.plant_context)
        X_WB = self._base_frame.CalcPoseInWorld(self.plant_context)
        R_BJc = (X_WB.rotation().inverse() @ X_WJc.rotation()).matrix()
        # the reaction is the force on the tool (the child) from the arm; the flange feels its opposite
        return -np.concatenate([R_BJc @ F_CJc.translational(), R_BJc @ F_CJc.rotational()])

    # ----- collision detection -------------------------------------------------------------
    def _check_blocked(self, q, qd, cycles: int) -> None:
        """A joint far from its reference and not moving toward it is blocked (a collision)."""
        lag = self.controller.q_ref - q
        stuck = (np.abs(lag) > BLOCKED_DEVIATION_RAD) & (lag * qd < BLOCKED_SPEED_RAD_S * np.abs(lag))
        self._blocked_s = self._blocked_s + cycles * self.period if stuck.any() else 0.0
        if self._blocked_s > BLOCKED_S and not self.controller.protective_stopped:
            j = int(np.argmax(np.where(stuck, np.abs(lag), 0.0)))
            self.controller.trigger_protective_stop(
                f"collision detected: joint {j + 1} blocked {abs(lag[j]):.3f} rad from its target")
            self._blocked_s, self._hold = 0.0, True

    def _arm_geometry_ids(self, scenario) -> set:
        robot = self.plant.GetModelInstanceByName(scenario.robot) if self.plant.HasModelInstanceNamed(
            scenario.robot) else None
        if robot is None:
            return set()
        ids = set()
        for body_index in self.plant.GetBodyIndices(robot):
            ids.update(self.plant.GetCollisionGeometriesForBody(self.plant.get_body(body_index)))
        return ids

    def _penetrating_pairs(self, depth: float) -> set:
        query = self.plant.get_geometry_query_input_port().Eval(self.plant_context)
        inspector = query.inspector()
        pairs = set()
        for pen in query.ComputePointPairPenetration():
            if pen.depth > depth and (pen.id_A in self._arm_geometries or pen.id_B in self._arm_geometries):
                pairs.add(tuple(sorted((inspector.GetName(pen.id_A), inspector.GetName(pen.id_B)))))
        return pairs

    # ----- test hooks ----------------------------------------------------------------------
    def admin(self, command: str) -> str:
        words = command.lower().split()
        with self.lock:
            c = self.controller
            if words == ["protective", "stop"]:
                c.trigger_protective_stop("requested on the dashboard (test hook)")
                return "protective stop"
            if words == ["emergency", "stop"]:
                c.set_emergency_stop(True)
                return "emergency stop"
            if words == ["release", "emergency", "stop"]:
                c.set_emergency_stop(False)
                return "emergency stop released"
            if words and words[0] in ("stall", "unplug"):
                seconds = _hook_seconds(words)
                if isinstance(seconds, str):
                    return seconds  # the error line; the connection stays up
            if words and words[0] == "stall":
                self.stall_until = time.perf_counter() + seconds
                return f"stalling {seconds:g} s"
            if words == ["drop", "clients"]:
                for conn in list(self.rtde_connections):
                    conn.close()
                return "dropped"
            if words and words[0] == "unplug":
                # the network link goes down: RTDE and script connections drop, new ones are refused
                self.unplugged_until = time.perf_counter() + seconds
                for conn in list(self.rtde_connections):
                    conn.close()
                if self.script_owner is not None:
                    try:
                        self.script_owner.shutdown(socket.SHUT_RDWR)
                    except OSError:
                        pass
                return f"unplugged {seconds:g} s"
            if words == ["state"]:
                return json.dumps(self.state())
            if words == ["targets"]:  # copied under the lock, summarised outside it: the cycle needs the lock
                received = list(self.controller.received_targets)
        if words == ["targets"]:
            return json.dumps(self.received_summary(received))
        return f"could not understand: 'lfdia {command}'"

    def state(self) -> dict:
        q = self.station.GetOutputPort("ur5e.position_measured").Eval(self.context)
        qd = self.station.GetOutputPort("ur5e.velocity_estimated").Eval(self.context)
        g = self.station.GetOutputPort("gripper.state").Eval(self.context)
        c = self.controller
        return {"t": c.t, "q": q.tolist(), "qd": qd.tolist(), "q_ref": c.q_ref.tolist(),
                "program_running": c.program_running, "protective_stopped": c.protective_stopped,
                "emergency_stopped": c.emergency_stopped, "digital_out": c.digital_out,
                "gripper_opening": float(g[0]), "ticks": self.ticks, "late_ticks": self.late_ticks,
                "worst_cost_s": self.worst_cost_s, "timing": self.timing(), "events": c.events[-20:],
                "workpiece": self._workpiece_state(),
                "obstacles": {n: {"p": p.tolist(), "q": q.tolist()} for n, (p, q) in self.tracked_poses().items()
                              if n not in ("workpiece", "assembly_point")},
                "obstacle_geometry": self._plant_obstacles.poses(self.plant_context),
                "tracking_published": 0 if self.publisher is None else self.publisher.published,
                "servo_t0": self.servo_t0, "clearance": self.clearance.report(),
                "tracking_followed": None if self.follower is None else self.follower.received}

    def _workpiece_state(self) -> dict | None:
        """The simulated dice: pose in W, grasped or not, grasp events, and how far it is from the jig."""
        if self.latch is None:
            return None
        from lfdia_drake.common.rotations import from_rigid_transform
        from lfdia_drake.diagrams.verification import workpiece_in_jig

        plant_context = self.plant.GetMyContextFromRoot(self.context)
        p, q = from_rigid_transform(self.plant.EvalBodyPoseInWorld(plant_context, self._dice))
        return {"p": p.tolist(), "q": q.tolist(), "grasped": bool(self.latch.active(self.context)),
                "grasp_events": [{"t_s": t, "event": e, "offset_m": o} for t, e, o in self.latch.events],
                **workpiece_in_jig(p, q, self.workpiece.X_WAssembly)}

    def received_summary(self, received=None) -> dict:
        """The joint targets received (``received``: a copy of ``controller.received_targets``; default it)."""
        received = list(self.controller.received_targets) if received is None else received
        targets = np.array([q for _, _, q in received]).reshape(-1, 6)
        lo, hi, _, _ = self.controller.limits.arrays()
        excess = 0.0 if len(targets) == 0 else float(max(np.max(targets - hi), np.max(lo - targets), 0.0))
        # the gaps between consecutive servoJ targets in controller time (what the arm saw of a client's stream)
        t = np.array([t for t, cmd, _ in received if cmd == SERVOJ])
        gaps = np.diff(t) if len(t) > 1 else np.zeros(0)
        return {"count": int(len(targets)), "max_beyond_limits_rad": excess,
                "commands": sorted({int(cmd) for _, cmd, _ in received}),
                "servoj_count": int(len(t)), "servoj_max_gap_s": float(gaps.max()) if len(gaps) else 0.0,
                "servoj_missed_cycles": int(np.sum(np.maximum(np.round(gaps / 0.002) - 1, 0)))}
