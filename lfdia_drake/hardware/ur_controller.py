"""The simulated UR controller's logic: ur_rtde's control-script register protocol, I/O, safety.

``ur_rtde``'s RTDEControlInterface uploads a URScript program
(``rtde_control.script``) and then talks to it through RTDE registers:
``input_int_register_0`` carries the command number, ``input_double_register_0..``
its arguments, ``input_int_register_1`` the async flag; the program answers
in ``output_int_register_0`` (1 = ready for a command, 2 = done with it) and
``output_int_register_2`` (async progress). This module is that program's
behaviour re-implemented as a state machine stepped once per controller
cycle (2 ms), plus what the controller itself does around it: joint and
speed limits, protective and emergency stops, the RTDE watchdog, digital
outputs. Command numbers and register layout are facts from ur_rtde 1.6's
sources; no code of it is used. No sockets and no Drake here: the server
(:mod:`lfdia_drake.apps.ur_sim`) feeds it inputs and a simulated plant.
"""

from __future__ import annotations

import re
from collections import deque

import numpy as np

from lfdia_drake.hardware.safety import JointLimits, within_limits
from lfdia_drake.hardware.ur_constants import RuntimeState
from lfdia_drake.hardware.ur_motion import JointMove, Trapezoid, limited_step, servo_step, stop_step

MOVEJ, MOVEL, MOVEL_FK, SPEEDJ, SERVOJ = 1, 3, 4, 9, 11
SPEED_STOP, SERVO_STOP, PROTECTIVE_STOP, STOPL, STOPJ, SET_WATCHDOG, STOP_SCRIPT = 15, 16, 31, 33, 34, 35, 255
STOP_NAMES = {SPEED_STOP: "speedStop", SERVO_STOP: "servoStop", STOPL: "stopL", STOPJ: "stopJ"}
#: commands the script runs without waiting for the client to clear them (rtde_control.script main loop)
REALTIME_COMMANDS = {24, 11, 9, 10, 6, 25, 26, 27, 38, 58, 66, 67, 68, 69, 70, 71}
#: names (ur_rtde 1.6's rtde_control.script) of commands the stand-in does not simulate; any of them,
#: or a number not listed, stops the program with a script error naming it
UNSIMULATED_NAMES = {
    2: "moveJ_IK", 6: "forceMode", 7: "forceModeStop", 8: "zeroFtSensor", 10: "speedL", 12: "servoC",
    17: "setPayload", 18: "teachMode", 19: "endTeachMode", 20: "forceModeSetDamping",
    21: "forceModeSetGainScaling", 25: "toolContact", 26: "getStepTime", 28: "getTargetWaypoint", 29: "setTcp",
    30: "getInverseKinematics", 36: "isPoseWithinSafetyLimits", 39: "poseTrans", 40: "getTCPOffset",
    41: "jogStart", 42: "jogStop", 44: "getForwardKinematics", 46: "getInverseKinematics (default TCP)",
    47: "isSteady", 51: "moveUntilContact", 53: "endFreedriveMode", 54: "getFreedriveStatus",
    56: "ftRtdeInputEnable", 57: "enableExternalFtSensor", 59: "setGravity", 62: "startContactDetection",
    63: "stopContactDetection", 64: "readContactDetection", 65: "setTargetPayload", 66: "directTorque",
    70: "getJacobian",
}
READY, DONE = 1, 2
#: deceleration of a controller-initiated stop (program stop, protective stop), rad/s^2
STOP_DECELERATION = 10.0


class UrControllerModel:
    """Controller state stepped at ``dt``; ``q_ref`` is the joint reference for the plant.

    ``fk(q) -> (p (3,) m, R (3, 3))`` and ``ik(p, R, q_near) -> q or None``
    give ``moveL`` its Cartesian line; without them moveL is refused with a
    protective stop.
    """

    def __init__(self, q0, *, limits: JointLimits | None = None, dt: float = 0.002, fk=None, ik=None):
        self.limits = limits or JointLimits()
        self.dt, self.fk, self.ik = dt, fk, ik
        self.t = 0.0
        self.q_ref, self.v_ref = np.asarray(q0, float).copy(), np.zeros(6)
        self.inputs = {}  # RTDE input variables, shared by all client connections
        self.out_int, self.out_double = [0] * 48, [0.0] * 48
        self.reg_offset = 0
        self.program_running, self.executing, self.busy = False, False, None
        self.motion = None  # (kind, data) of the active motion
        self.watchdog_period, self.last_kick = None, None
        self.protective_stopped, self.emergency_stopped = False, False
        self.digital_out = 0  # bits 0-7 standard, 8-15 configurable, 16-17 tool
        self.speed_fraction = 1.0
        self.events = []  # (t, text): what the controller did, for the log and the tests
        # (t, command, q (6,)) of the joint targets received (the last 10 min at 500 Hz)
        self.received_targets = deque(maxlen=300_000)
        self._async = [0, 0]  # write count, operation id
        self.script_error = None  # the last command refused (see refuse_command)
        self.programs_started = 0  # control scripts started so far (each client's run uploads one)

    # ----- inputs from clients -------------------------------------------------------------
    def write_inputs(self, values: dict) -> None:
        """Apply one received RTDE input data package (name -> value)."""
        self.inputs.update(values)
        key = f"input_int_register_{self.reg_offset}"
        if key in values:
            self.last_kick = self.t
            if values[key] in (MOVEJ, MOVEL_FK, SERVOJ):  # log every joint target as received
                self.received_targets.append((self.t, int(values[key]), self._q_from_registers()))
        self._apply_outputs("standard_digital_output", 0, values)
        self._apply_outputs("configurable_digital_output", 8, values)
        self._apply_outputs("tool_digital_output", 16, values)
        if values.get("speed_slider_mask", 0) & 1 and "speed_slider_fraction" in values:
            self.speed_fraction = float(np.clip(values["speed_slider_fraction"], 0.0, 1.0))

    def _apply_outputs(self, field: str, shift: int, values: dict) -> None:
        if f"{field}_mask" in values and field in values:
            mask, level = int(values[f"{field}_mask"]) << shift, int(values[field]) << shift
            self.digital_out = (self.digital_out & ~mask) | (level & mask)

    def upload_program(self, text: str) -> bool:
        """A script arrived on the script port; only ur_rtde's control script is interpreted."""
        if "rtde_control" not in text and "signal_ready" not in text:
            self._event(f"ignored a script that is not ur_rtde's control script ({len(text)} bytes)")
            return False
        if self.protective_stopped or self.emergency_stopped:
            self._event("script refused: the arm is in a protective or emergency stop")
            return False
        # ur_rtde injects the offset after the comment "# int register offset" (on the next line)
        m = re.search(r"global\s+reg_offset_int\s*=\s*(?:#[^\n]*\n)?\s*(\d+)", text)
        self.reg_offset = int(m.group(1)) if m else 0
        self.program_running, self.executing, self.busy, self.motion = True, False, None, None
        self.watchdog_period = None
        self.programs_started += 1
        self.out_int[self.reg_offset] = READY
        self._async_progress(-1)
        self._event(f"control script started (register offset {self.reg_offset})")
        return True

    def stop_program(self, reason: str) -> None:
        if self.program_running:
            self._event(f"program stopped: {reason}")
        self.program_running, self.busy, self.executing = False, None, False
        self.watchdog_period = None
        self._controller_stop()

    def trigger_protective_stop(self, reason: str) -> None:
        if not self.protective_stopped:
            self._event(f"protective stop: {reason}")
        self.protective_stopped = True
        self.stop_program(f"protective stop ({reason})")

    def unlock_protective_stop(self) -> bool:
        was, self.protective_stopped = self.protective_stopped, False
        return was

    def set_emergency_stop(self, pressed: bool) -> None:
        self.emergency_stopped = bool(pressed)
        if pressed:
            self._event("emergency stop")
            self.stop_program("emergency stop")

    # ----- one controller cycle ------------------------------------------------------------
    def step(self) -> np.ndarray:
        """Advance ``dt``: script main loop, watchdog, motion, limits. Returns q_ref (6,) rad."""
        self.t += self.dt
        if self.program_running and self.watchdog_period is not None and self.last_kick is not None:
            if self.t - self.last_kick > self.watchdog_period:
                self.stop_program(f"RTDE watchdog: input_int_register_{self.reg_offset} not updated for "
                                  f"{self.t - self.last_kick:.3f} s")
        if self.program_running:
            self._script_cycle()
        self._advance_motion()
        return self.q_ref

    def _script_cycle(self) -> None:
        o = self.reg_offset
        if self.busy is not None:
            if self.motion is None:
                self.busy = None
                self.out_int[o] = DONE
            return
        cmd = int(self.inputs.get(f"input_int_register_{o}", 0))
        if cmd in REALTIME_COMMANDS:
            self._process(cmd)
            self.out_int[o] = READY
        elif cmd == 0:
            self.executing = False
            self.out_int[o] = READY
        elif not self.executing:
            self.executing = True
            blocking = self._process(cmd)
            if cmd == STOP_SCRIPT or not self.program_running:  # a refused command is never "done"
                return
            if blocking and self.motion is not None:
                self.busy = cmd
            else:
                self.out_int[o] = DONE

    def _reg(self, kind: str, i: int):
        return self.inputs.get(f"input_{kind}_register_{i + self.reg_offset}", 0.0 if kind == "double" else 0)

    def _q_from_registers(self, start: int = 0) -> np.ndarray:
        return np.array([self._reg("double", start + i) for i in range(6)], float)

    def _process(self, cmd: int) -> bool:
        """Run command ``cmd``; returns True if it blocks the script until its motion ends."""
        _, _, vmax, amax = self.limits.arrays()
        sync = int(self._reg("int", 1)) != 1
        if cmd in (MOVEJ, MOVEL_FK, SERVOJ):
            q = self._q_from_registers()
            if not within_limits(q, self.limits):
                self.trigger_protective_stop(f"command {cmd}: target {np.round(q, 4).tolist()} beyond joint limits")
                return False
        if cmd == MOVEJ:
            v = min(self._reg("double", 6), float(vmax.min())) * self.speed_fraction
            a = min(self._reg("double", 7), float(amax.max()))
            self.motion = ("movej", (JointMove(self.q_ref, q, v=max(v, 1e-6), a=max(a, 1e-6)), self.t))
            self._async_started(not sync)
            return sync
        if cmd in (MOVEL, MOVEL_FK):
            return self._start_movel(cmd, sync)
        if cmd == SERVOJ:
            self.motion = ("servoj", (q, self._reg("double", 9), self._reg("double", 10)))
        elif cmd == SPEEDJ:
            self.motion = ("speedj", (self._q_from_registers(), max(self._reg("double", 6), 1e-6)))
        elif cmd in (SPEED_STOP, SERVO_STOP, STOPJ, STOPL):
            self.motion = ("stop", max(self._reg("double", 0), 1e-3))
            self._event(f"{STOP_NAMES[cmd]} at {self.motion[1]:g} rad/s^2")
            return cmd in (SPEED_STOP, SERVO_STOP) or sync
        elif cmd == SET_WATCHDOG:
            frequency = self._reg("double", 0)
            self.watchdog_period = 1.0 / frequency if frequency > 0 else None
            self.last_kick = self.t
            self._event(f"RTDE watchdog set: {frequency:g} Hz on input_int_register_{self.reg_offset}")
        elif cmd == PROTECTIVE_STOP:
            self.trigger_protective_stop("requested by the client (triggerProtectiveStop)")
        elif cmd == STOP_SCRIPT:
            self.stop_program("stopScript from the client")
        else:
            self.refuse_command(cmd)
        return False

    def refuse_command(self, cmd: int) -> None:
        """A command the stand-in does not simulate: a script error that stops the program (as a runtime
        error on a real controller does), so the client's call fails instead of being told it was done."""
        self.script_error = (f"command {cmd} ({UNSIMULATED_NAMES.get(cmd, 'unknown command')}) is not simulated "
                             "by lfdia ur-sim")
        self._event(f"script error: {self.script_error}")
        self.stop_program(f"script error: {self.script_error}")

    def _start_movel(self, cmd: int, sync: bool) -> bool:
        if self.fk is None or self.ik is None:
            self.trigger_protective_stop("moveL needs kinematics, none given to the simulated controller")
            return False
        from scipy.spatial.transform import Rotation

        regs = self._q_from_registers()
        if cmd == MOVEL_FK:
            p1, R1 = self.fk(regs)
        else:
            p1, R1 = regs[:3], Rotation.from_rotvec(regs[3:]).as_matrix()
        p0, R0 = self.fk(self.q_ref)
        v = max(self._reg("double", 6) * self.speed_fraction, 1e-6)
        a = max(self._reg("double", 7), 1e-6)
        length = float(np.linalg.norm(np.asarray(p1) - p0))
        angle = float(Rotation.from_matrix(np.asarray(R0).T @ R1).magnitude())
        # tool speed v in m/s; a pure rotation uses v as rad/s (UR does the same)
        profile = Trapezoid(length if length > 1e-6 else angle, v, a)
        self.motion = ("movel", (p0, R0, np.asarray(p1, float), np.asarray(R1, float), profile, self.t))
        self._async_started(not sync)
        return sync

    # ----- motion --------------------------------------------------------------------------
    def _advance_motion(self) -> None:
        lo, hi, vmax, amax = self.limits.arrays()
        dt, q_prev = self.dt, self.q_ref.copy()
        kind, data = self.motion if self.motion is not None else (None, None)
        if kind == "movej":
            move, t0 = data
            self.q_ref = move.position(self.t - t0)
            if move.done(self.t - t0):
                self._finish_motion()
        elif kind == "movel":
            self._movel_tick(*data)
        elif kind == "servoj":
            target, lookahead, gain = data
            self.q_ref, self.v_ref = servo_step(self.q_ref, self.v_ref, target, dt, lookahead_time=max(lookahead, 0.03),
                                                gain=gain or 300.0, vmax=vmax, amax=amax)
        elif kind == "speedj":
            qd, a = data
            self.q_ref, self.v_ref = limited_step(self.q_ref, self.v_ref, qd, dt, vmax=vmax, amax=min(a, amax.max()))
        elif kind == "stop":
            self.q_ref, self.v_ref = stop_step(self.q_ref, self.v_ref, dt, deceleration=data)
            if np.all(np.abs(self.v_ref) < 1e-9):
                self._finish_motion()
        if kind in ("movej", "movel"):
            self.v_ref = (self.q_ref - q_prev) / dt
        elif kind is None:
            self.v_ref = np.zeros(6)
        # the controller's own safety layer: speed and position limits
        v = np.clip(self.v_ref, -vmax, vmax)
        self.q_ref = np.clip(q_prev + v * dt, lo, hi)
        self.v_ref = (self.q_ref - q_prev) / dt

    def _movel_tick(self, p0, R0, p1, R1, profile, t0) -> None:
        from scipy.spatial.transform import Rotation, Slerp

        tau = self.t - t0
        s = profile.distance(tau) / profile.D if profile.D > 0 else 1.0
        R = Slerp([0.0, 1.0], Rotation.from_matrix([R0, R1]))([s]).as_matrix()[0]
        q = self.ik(p0 + s * (p1 - p0), R, self.q_ref)
        if q is None:
            self.trigger_protective_stop(f"moveL: no IK solution at s = {s:.3f} of the line")
            return
        self.q_ref = np.asarray(q, float)
        if tau >= profile.duration:
            self._finish_motion()

    def _finish_motion(self) -> None:
        kind = self.motion[0]
        self.motion = None
        self.v_ref = np.zeros(6) if kind != "stop" else self.v_ref
        if kind in ("movej", "movel"):
            self._async_progress(-1)

    def _controller_stop(self) -> None:
        self.motion = ("stop", STOP_DECELERATION)

    # ----- outputs -------------------------------------------------------------------------
    def _async_started(self, is_async: bool) -> None:
        if is_async:
            self._async_progress(0)

    def _async_progress(self, value: int) -> None:
        """output_int_register_2: change count (bits 16-22), operation id (24-30), running bit 15."""
        self._async[0] = (self._async[0] + 1) % 128
        if value == 0:
            self._async[1] = (self._async[1] + 1) % 128
        reg = self._async[0] * 65536 + self._async[1] * 16777216
        if value >= 0:
            reg += min(value, 32767) + 32768
        self.out_int[2 + self.reg_offset] = reg

    def _event(self, text: str) -> None:
        self.events.append((round(self.t, 4), text))

    @property
    def runtime_state(self) -> int:
        return RuntimeState.PLAYING if self.program_running else RuntimeState.STOPPED

    @property
    def moving(self) -> bool:
        return self.motion is not None or bool(np.any(np.abs(self.v_ref) > 1e-9))
