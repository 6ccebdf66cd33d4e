"""The UR RTDE hardware station: the same ports as the simulated station, on a real (or stand-in) arm.

``MakeStation(scenario, hardware=True, robot_ip=...)`` returns a Diagram
named "station" with :data:`STATION_PORTS`; inside it one
:class:`UrRtdeDriver` runs every 2 ms (500 Hz): it reads the controller
state through ``RTDEReceiveInterface``, checks it (connection, protective
and emergency stop, program running, a stale controller clock, its own
deadline), clamps the commanded joints to position, velocity and
acceleration limits and streams them with ``servoJ``; the gripper command
goes to a :class:`~lfdia_drake.hardware.gripper.Gripper` (default: a tool
digital output through ``RTDEIOInterface``).

With ``RtdeStationConfig.control_period`` set (the live closed loop: 10 ms)
the driver updates at that rate instead and sends nothing itself: it pushes
each step's target into the buffer of a
:class:`~lfdia_drake.hardware.servo_sender.ServoSender` thread (started by
:func:`~lfdia_drake.diagrams.hardware_loop.run_hardware`), which streams at
500 Hz with the same checks and clamp, and reports what the sender read
last.

Nothing moves until :meth:`RtdeSession.move_to_start` was called with a
passed verification and the operator's confirmation: it ``moveJ``s to the
start configuration, arms the controller's RTDE watchdog and only then
lets the driver stream. Any fault stops the arm (``servoStop``) once, is
latched in :attr:`RtdeSession.stop_reason` and nothing more is sent.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.containers import namedview
from pydrake.systems.framework import BasicVector, DiagramBuilder, EventStatus, LeafSystem

from lfdia_drake.common.errors import HardwareError, InputError
from lfdia_drake.common.values import check_positive
from lfdia_drake.hardware.connection import RtdeLink, open_rtde
from lfdia_drake.hardware.gripper import DigitalOutputGripper, DigitalOutputMapping
from lfdia_drake.hardware.safety import (DeadlineWatchdog, JointLimits, StopReason, clamp_joint_command,
                                         read_fault, require_verified, settled_fault,
                                         stop_reason_from_status, within_limits)
from lfdia_drake.systems.state_views import span, vector_fields


@dataclass
class RtdeStationConfig:
    """Parameters of the hardware station (SI units).

    ``lookahead_time`` (s, 0.03..0.2) and ``gain`` (100..2000) are servoJ's;
    ``deadline_s`` the longest tolerated gap between two ticks and
    ``stale_s`` the longest the controller's timestamp may stand still
    before the station stops; ``controller_watchdog_hz`` the minimum command
    rate the controller itself enforces (ur_rtde ``setWatchdog``).
    """

    period: float = 0.002
    lookahead_time: float = 0.1
    gain: float = 300.0
    limits: JointLimits = field(default_factory=JointLimits)
    deadline_s: float = 0.02
    stale_s: float = 0.05
    controller_watchdog_hz: float = 10.0
    connect_timeout_s: float = 2.0
    stop_deceleration: float = 4.0
    stop_wait_s: float = 1.0
    move_speed: float = 0.5
    move_acceleration: float = 1.0
    start_tolerance: float = 0.01
    gripper: DigitalOutputMapping | None = None  # default: tool output 0, open = the scenario's opening
    spin_s: float | None = None  # busy-wait before each tick (run_hardware); None: its default, 300 us
    realtime_priority: int | None = None  # SCHED_FIFO priority of the loop thread (run_hardware); None: not
    loop_cpu: int | None = None  # a core of the loop's own, busy-waiting unless spin_s is set (run_hardware)
    # None: the Diagram itself ticks at ``period`` and sends (the 500 Hz driver). A control period (s, e.g.
    # 0.01): the Diagram runs at that rate and a ServoSender thread sends at ``period`` from a buffer that
    # trails the Diagram by ``buffer_delay_s`` (its stall budget; a longer stall pauses the playback); it stops
    # the arm after ``starve_s`` without targets and when a measured joint is more than
    # ``max_tracking_error_rad`` from the one sent
    control_period: float | None = None
    buffer_delay_s: float = 0.04
    starve_s: float = 1.0
    max_tracking_error_rad: float | None = 0.3
    # with a control period: "process" (the sender in a process of its own, out of reach of this process's GIL;
    # lfdia_drake/hardware/servo_process.py) or "thread" (in this process; used when the caller hands in its
    # own link or gripper object, which cannot cross to another process)
    sender: str = "process"
    # with a control period: SCHED_FIFO priority of the Diagram's own thread (None: not), below the sender's. A
    # Diagram at the CPU share of an ordinary process falls behind real time beside CPU-bound neighbours (the
    # playback pauses, the arm waits, a tracked obstacle does not); at a real-time priority its steps come first
    # and the sends still before them (docs/ur_rtde.md)
    diagram_priority: int | None = None

    def command_latency_s(self) -> float:
        """s from the Diagram's command to the arm being there, by design (no stall, no clamp): servoJ's time
        constant (:func:`~lfdia_drake.hardware.ur_motion.servoj_time_constant`: a follower of a steadily moving
        target trails it by that time) and one controller cycle; with a control period also the sender's buffer
        (``buffer_delay_s``: the playback trails the Diagram by it) and the motion generator's ramp over one
        control period. What the arm run's tracking check allows for (diagrams/hardware_verification.py)."""
        from lfdia_drake.hardware.ur_motion import servoj_time_constant

        pipeline = 0.0 if self.control_period is None else self.buffer_delay_s + self.control_period
        return pipeline + servoj_time_constant(self.lookahead_time, self.gain) + self.period

    def __post_init__(self):
        for name in ("period", "deadline_s", "stale_s", "controller_watchdog_hz", "connect_timeout_s",
                     "stop_deceleration", "stop_wait_s", "move_speed", "move_acceleration", "start_tolerance"):
            check_positive(getattr(self, name), name=f"RtdeStationConfig.{name}")
        for name, lo, hi in (("lookahead_time", 0.03, 0.2), ("gain", 100.0, 2000.0)):  # servoJ's ranges
            if not lo <= getattr(self, name) <= hi:
                raise InputError(f"RtdeStationConfig.{name} = {getattr(self, name)} must be in [{lo:g}, {hi:g}]")
        if self.loop_cpu is not None and not (isinstance(self.loop_cpu, int) and self.loop_cpu >= 0):
            raise InputError(f"RtdeStationConfig.loop_cpu = {self.loop_cpu!r} must be a core number >= 0 or None")
        if self.control_period is not None:
            check_positive(self.control_period, name="RtdeStationConfig.control_period")
            ratio = self.control_period / self.period
            if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
                raise InputError(f"RtdeStationConfig.control_period = {self.control_period} s must be a whole "
                                 f"multiple of the period {self.period} s")
            for name in ("buffer_delay_s", "starve_s"):
                check_positive(getattr(self, name), name=f"RtdeStationConfig.{name}")
            if self.buffer_delay_s < self.control_period:
                raise InputError(f"RtdeStationConfig.buffer_delay_s = {self.buffer_delay_s} s must be at least "
                                 f"the control period {self.control_period} s")
        if self.sender not in ("process", "thread"):
            raise InputError(f"RtdeStationConfig.sender = {self.sender!r} must be 'process' or 'thread'")
        if not self.deadline_s > self.period:
            raise InputError(f"RtdeStationConfig.deadline_s = {self.deadline_s} must exceed the period "
                             f"{self.period} s")


def _quiet_call(fn, *args):
    try:
        fn(*args)
    except RuntimeError:
        pass


class RtdeSession:
    """The live connection of a hardware station: arming, stopping, what was sent."""

    def __init__(self, link: RtdeLink, config: RtdeStationConfig, gripper):
        self.link, self.config, self.gripper = link, config, gripper
        self.armed, self._rearm = False, False
        self.stop_reason: StopReason | None = None
        self.stop_detail = ""
        self.watchdog = DeadlineWatchdog(deadline_s=config.deadline_s, stale_s=config.stale_s)
        self.sent_count, self.clamped_count = 0, 0
        self.max_tracking_error = 0.0
        self.sender = None  # the ServoSender while one streams (control_period set)
        # held around "still armed? then servoJ" by the sender and by stop(): no command after the servoStop
        self.command_lock = threading.RLock()

    def move_to_start(self, q_start, *, verification, confirmed: bool) -> None:
        """moveJ to ``q_start`` (6,) rad after the checks, then arm streaming."""
        require_verified(verification, confirmed=confirmed)
        q_start = np.asarray(q_start, float)
        if q_start.shape != (6,) or not within_limits(q_start, self.config.limits):
            raise HardwareError(f"start configuration {np.round(q_start, 4).tolist()} rad is outside the joint limits")
        self._check_healthy("before moveJ")
        c = self.config
        if not self.link.control.moveJ(q_start.tolist(), c.move_speed, c.move_acceleration):
            self._check_healthy("during moveJ")
            raise HardwareError("moveJ to the start configuration was refused by the controller")
        err = float(np.max(np.abs(np.asarray(self.link.receive.getActualQ()) - q_start)))
        if err > c.start_tolerance:
            raise HardwareError(f"moveJ ended {err:.4f} rad from the start configuration "
                                f"(tolerance {c.start_tolerance} rad)")
        if not self.link.control.setWatchdog(c.controller_watchdog_hz):
            raise HardwareError("the controller refused setWatchdog")
        self.armed, self._rearm = True, True

    def _check_healthy(self, when: str) -> None:
        reason = self.read_fault()
        if reason is not None:
            raise HardwareError(f"{reason.value} {when}")

    def read_fault(self) -> StopReason | None:
        return read_fault(self.link)

    def settled_fault(self, wait_s: float = 0.02) -> StopReason | None:
        """:func:`~lfdia_drake.hardware.safety.settled_fault` on this session's link."""
        return settled_fault(self.link, self.config.period, wait_s)

    def stop(self, reason: StopReason, detail: str = "") -> None:
        """Stop the arm once and latch the reason; nothing is sent afterwards.

        ``servoStop`` waits for the controller's acknowledgement, which a
        stalled controller never gives: it runs in a thread (ur_rtde releases
        the GIL) joined for at most ``stop_wait_s``. Whether it got through or
        not, the controller's own RTDE watchdog (armed in
        :meth:`move_to_start`) stops the program once no command refreshes it.
        """
        with self.command_lock:
            if self.stop_reason is not None:
                return
            self.stop_reason, self.stop_detail = reason, detail
            control, was_armed = self.link.control, self.armed
            self.armed = False
        if was_armed and control is not None and reason is not StopReason.CONNECTION_LOST:
            worker = threading.Thread(target=_quiet_call, args=(control.servoStop, self.config.stop_deceleration),
                                      daemon=True)
            worker.start()
            self._stopping = worker
            worker.join(self.config.stop_wait_s)
            if worker.is_alive():
                note = "servoStop not acknowledged (the controller's watchdog stops the program)"
                self.stop_detail = f"{detail}; {note}" if detail else note

    def close(self) -> None:
        if self.stop_reason is None:
            self.stop(StopReason.FINISHED)
        if getattr(self, "_stopping", None) is not None:
            # a servoStop not yet answered first: a stopScript now would overwrite it in the controller's
            # command register before a slow controller read it (the arm then stops without the servoStop)
            self._stopping.join(10.0)
        if self.link.control is not None and self.link.control.isConnected():
            try:
                self.link.control.stopScript()
            except RuntimeError:
                pass
        self.link.close()


#: The driver's discrete state. What the arm reported: measured joints q (rad) and qd (rad/s), the gripper's
#: opening (m) and rate (m/s), the TCP pose (x, y, z m and rotation vector rad, robot base frame), the TCP
#: wrench (N, N m), robot_mode, safety_status_bits and runtime_state as RTDE reports them. What the update
#: decided for the publish event to send: the clamped command q_sent (rad) and its velocity v_sent (rad/s),
#: send (1: send this step), clamped (1: the clamp changed the command), the time (s) and the raw command
#: (q_command rad, gripper_command m) of the update.
DriverState = namedview("DriverState", vector_fields("q", 6) + vector_fields("qd", 6) + vector_fields("q_sent", 6)
                        + vector_fields("v_sent", 6) + ["gripper_opening", "gripper_rate"] + vector_fields("tcp", 6)
                        + vector_fields("wrench", 6) + ["robot_mode", "safety_status_bits", "runtime_state"]
                        + ["send", "clamped", "command_time"] + vector_fields("q_command", 6) + ["gripper_command"])
_FIELDS = DriverState.get_fields()
_Q, _QD, _Q_SENT, _V_SENT, _TCP, _WRENCH, _Q_COMMAND = (span(DriverState, f"{n}_0", 6) for n in (
    "q", "qd", "q_sent", "v_sent", "tcp", "wrench", "q_command"))
_GRIPPER, _STATUS = span(DriverState, "gripper_opening", 2), span(DriverState, "robot_mode", 3)
#: output port -> its part of the state
_OUTPUTS = {"ur5e.position_measured": _Q, "ur5e.velocity_estimated": _QD, "ur5e.position_sent": _Q_SENT,
            "gripper.state": _GRIPPER, "ur5e.tcp_pose_measured": _TCP, "ur5e.tcp_wrench_measured": _WRENCH,
            "ur5e.status": _STATUS}


class UrRtdeDriver(LeafSystem):
    """Reads the arm, checks safety and clamps every ``config.period`` s (a discrete update); sends
    (servoJ, the gripper, or the ServoSender's buffer) in a publish event.

    Discrete state: :data:`DriverState`. The publish event at ``t + period``
    sends what the update at ``t`` decided; the Simulator runs the two back
    to back in one ``AdvanceTo`` (:func:`~lfdia_drake.diagrams.hardware_loop.run_hardware`
    advances one period a tick), so the command leaves in the tick that read
    the arm, as before. Nothing is sent unless the session is still armed.
    """

    def __init__(self, session: RtdeSession):
        super().__init__()
        self.session = session
        self._state = self.DeclareDiscreteState(len(_FIELDS))
        self._q_in = self.DeclareVectorInputPort("ur5e.position", 6)
        self._g_in = self.DeclareVectorInputPort("gripper.command", 1)
        for name, part in _OUTPUTS.items():
            self.DeclareVectorOutputPort(name, part.stop - part.start, self._make_output(part),
                                         prerequisites_of_calc={self.xd_ticket()})
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        c = session.config
        step = c.control_period or c.period
        self.DeclarePeriodicDiscreteUpdateEvent(step, 0.0, self._update)
        self.DeclarePeriodicPublishEvent(step, 0.0, self._publish)

    def _make_output(self, part: slice):
        def calc(context, output: BasicVector):
            output.SetFromVector(context.get_discrete_state(self._state).value()[part])
        return calc

    def _read(self, x) -> None:
        """Measured joints, velocities, TCP pose and wrench, status into the state vector ``x``."""
        r = self.session.link.receive
        x[_Q], x[_QD] = r.getActualQ(), r.getActualQd()
        x[_TCP], x[_WRENCH] = r.getActualTCPPose(), r.getActualTCPForce()
        # runtime state first: the safety bits read after it are from the same or a newer package,
        # so a protective stop is not mistaken for a plain program stop
        runtime = r.getRuntimeState()
        x[_STATUS] = r.getRobotMode(), r.getSafetyStatusBits(), runtime

    def _initialize(self, context, state):
        x = DriverState(np.zeros(len(_FIELDS)))
        self._read(x)
        x[_Q_SENT] = x[_Q]
        if self.session.gripper is not None:
            x[_GRIPPER] = self.session.gripper.state()
        state.get_mutable_vector(self._state).SetFromVector(x[:])
        return EventStatus.Succeeded()

    def _update(self, context, state):
        s = self.session
        # the update's state starts as a copy of the context's: changed in place, no copy back
        x = DriverState(state.get_mutable_vector(self._state).get_mutable_value())
        x.send, x.command_time = 0.0, context.get_time()
        try:
            self._tick(context, s, x)
        except (RuntimeError, HardwareError) as exc:  # ur_rtde raises on a broken connection
            x.send = 0.0
            s.stop(StopReason.CONNECTION_LOST, detail=f"at t = {context.get_time():.3f} s: {exc}")
        return EventStatus.Succeeded()

    def _tick(self, context, s: RtdeSession, x) -> None:
        if s.sender is not None:
            self._buffered_tick(context, s, x)
            return
        connected = s.link.connected()
        if connected:
            self._read(x)  # one read of the state per tick: the status below is that of the joints read
            fault = stop_reason_from_status(int(x.safety_status_bits), int(x.runtime_state))
        else:
            fault = StopReason.CONNECTION_LOST
        if s.armed and fault is None:
            fault = s.watchdog.tick(time.perf_counter(), s.link.receive.getTimestamp())
        if s.armed and fault is not None:
            s.stop(fault, detail=f"at t = {context.get_time():.3f} s")
        if s.armed:
            self._clamp(context, s, x)
        else:
            x[_Q_SENT], x[_V_SENT] = x[_Q], 0.0
        if s.gripper is not None and connected:
            x[_GRIPPER] = s.gripper.state()

    def _buffered_tick(self, context, s: RtdeSession, x) -> None:
        """With a ServoSender streaming: the state it read last; this step's target for the publish event."""
        snap = s.sender.snapshot()
        if snap is not None:
            q, qd, tcp, force, status, q_sent, v_sent, g = snap
            x[_Q], x[_QD], x[_Q_SENT], x[_V_SENT] = q, qd, q_sent, v_sent
            x[_GRIPPER], x[_TCP], x[_WRENCH], x[_STATUS] = g, tcp, force, status
        if s.armed:
            x[_Q_COMMAND], x.gripper_command, x.send = self._q_in.Eval(context), self._g_in.Eval(context)[0], 1.0

    def _clamp(self, context, s: RtdeSession, x) -> None:
        """The clamped command (and the gripper's) for the publish event to send."""
        c = s.config
        if s._rearm:
            x[_Q_SENT], x[_V_SENT], s._rearm = x[_Q], 0.0, False
        q, v, clamped = clamp_joint_command(self._q_in.Eval(context), x[_Q_SENT], x[_V_SENT], c.period, c.limits)
        x[_Q_SENT], x[_V_SENT], x.clamped, x.send = q, v, float(clamped), 1.0
        x.gripper_command = self._g_in.Eval(context)[0]

    def _publish(self, context):
        x = DriverState(context.get_discrete_state(self._state).value())
        s = self.session
        if x.send < 0.5 or not s.armed:
            return EventStatus.DidNothing()
        try:
            if s.sender is not None:
                s.sender.push(float(x.command_time), x[_Q_COMMAND].copy(), float(x.gripper_command))
            else:
                self._send(s, x)
        except (RuntimeError, HardwareError) as exc:  # ur_rtde raises on a broken connection
            s.stop(StopReason.CONNECTION_LOST, detail=f"at t = {x.command_time:.3f} s: {exc}")
        return EventStatus.Succeeded()

    def _send(self, s: RtdeSession, x) -> None:
        """Stream the clamped command (servoJ), then the gripper."""
        c = s.config
        q_sent = x[_Q_SENT].tolist()
        if not s.link.control.servoJ(q_sent, 0.5, 0.5, c.period, c.lookahead_time, c.gain):
            s.stop(s.settled_fault() or StopReason.PROGRAM_STOPPED, detail="servoJ refused by the controller")
            return
        s.sent_count += 1
        s.clamped_count += int(x.clamped > 0.5)
        measured = x[_Q].tolist()
        s.max_tracking_error = max(s.max_tracking_error, *(abs(a - b) for a, b in zip(measured, q_sent)))
        if s.gripper is not None:
            s.gripper.command(float(x.gripper_command))


def MakeHardwareStation(scenario, *, robot_ip: str, config: RtdeStationConfig | None = None, gripper=None,
                        link: RtdeLink | None = None):
    """The hardware station Diagram: named "station", the ports of STATION_PORTS, plus the outputs
    ``ur5e.position_sent`` (the clamped command streamed), ``ur5e.tcp_pose_measured``,
    ``ur5e.tcp_wrench_measured`` and ``ur5e.status`` (see :class:`UrRtdeDriver`).

    ``gripper`` replaces the default digital-output gripper (any
    :class:`~lfdia_drake.hardware.gripper.Gripper`); ``link`` an already
    opened connection. The session is ``station_session(station)``.
    """
    config = config or RtdeStationConfig()
    mapping = config.gripper or DigitalOutputMapping(open_opening_m=scenario.initial_gripper_opening)
    if link is None and gripper is None and config.control_period is not None and config.sender == "process":
        from lfdia_drake.hardware.servo_process import SenderConfig, open_with_sender_process

        sender = SenderConfig(period=config.period, lookahead_time=config.lookahead_time, gain=config.gain,
                              limits=config.limits, deadline_s=config.deadline_s, stale_s=config.stale_s,
                              realtime_priority=config.realtime_priority,
                              stop_wait_s=config.stop_wait_s)
        link = open_with_sender_process(robot_ip, frequency=1.0 / config.period, timeout_s=config.connect_timeout_s,
                                        config=sender, mapping=mapping)
        gripper = DigitalOutputGripper(None, link.receive, mapping)  # its state; the sender process commands it
    if link is None:
        link = open_rtde(robot_ip, frequency=1.0 / config.period, timeout_s=config.connect_timeout_s)
    if gripper is None and link.io is not None:
        gripper = DigitalOutputGripper(link.io, link.receive, mapping)
    session = RtdeSession(link, config, gripper)
    builder = DiagramBuilder()
    driver = builder.AddNamedSystem("ur5e.rtde_driver", UrRtdeDriver(session))
    for name in ("ur5e.position", "gripper.command"):
        builder.ExportInput(driver.GetInputPort(name), name)
    for name in ("ur5e.position_measured", "ur5e.velocity_estimated", "gripper.state", "ur5e.position_sent",
                 "ur5e.tcp_pose_measured", "ur5e.tcp_wrench_measured", "ur5e.status"):
        builder.ExportOutput(driver.GetOutputPort(name), name)
    diagram = builder.Build()
    diagram.set_name("station")
    return diagram


def station_session(station) -> RtdeSession:
    """The :class:`RtdeSession` of a hardware station Diagram."""
    return station.GetSubsystemByName("ur5e.rtde_driver").session
