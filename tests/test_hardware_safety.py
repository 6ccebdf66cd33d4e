"""Safety logic of the hardware station (pure): clamping, watchdog, status decoding, verification gate."""

import numpy as np
import pytest

from lfdia_drake.common.errors import HardwareError, InputError
from lfdia_drake.hardware.gripper import DigitalOutputMapping
from lfdia_drake.hardware.safety import (DeadlineWatchdog, JointLimits, StopReason, clamp_joint_command,
                                         require_verified, stop_reason_from_status, within_limits)
from lfdia_drake.hardware.ur_motion import JointMove, Trapezoid


def test_clamped_commands_never_exceed_any_limit_seeded_property():
    """Random walks of wild commands: every step stays inside position, velocity and acceleration limits."""
    rng = np.random.default_rng(11)
    limits = JointLimits()
    lo, hi, vmax, amax = limits.arrays()
    dt = 0.002
    for _ in range(20):
        q = rng.uniform(lo * 0.9, hi * 0.9)
        v = np.zeros(6)
        for _ in range(400):
            cmd = q + rng.normal(0.0, 2.0, 6) if rng.random() < 0.7 else rng.uniform(-20, 20, 6)
            q_new, v_new, _ = clamp_joint_command(cmd, q, v, dt, limits)
            assert np.all(q_new >= lo - 1e-12) and np.all(q_new <= hi + 1e-12)
            assert np.all(np.abs(v_new) <= vmax + 1e-9)
            assert np.all(np.abs(v_new - v) <= amax * dt + 1e-9)
            q, v = q_new, v_new


def test_clamp_brakes_before_a_position_limit():
    """Driving at full speed toward the elbow limit: it stops at the limit without an acceleration spike."""
    limits = JointLimits()
    _, hi, vmax, amax = limits.arrays()
    q, v = np.zeros(6), np.zeros(6)
    q[2] = hi[2] - 0.5
    v[2] = vmax[2]
    for _ in range(2000):
        q_new, v_new, _ = clamp_joint_command(q + 10.0, q, v, 0.002, limits)
        assert abs(v_new[2] - v[2]) <= amax[2] * 0.002 + 1e-9
        q, v = q_new, v_new
    assert q[2] <= hi[2] + 1e-12 and abs(v[2]) < 1e-6 and hi[2] - q[2] < 1e-3


def test_clamp_passes_a_feasible_command_unchanged():
    limits = JointLimits()
    q = np.full(6, 0.3)
    q_new, v_new, clamped = clamp_joint_command(q + 1e-4, q, np.full(6, 0.04), 0.002, limits)
    assert not clamped and np.allclose(q_new, q + 1e-4) and np.allclose(v_new, 0.05)


def test_clamp_refuses_nan():
    with pytest.raises(HardwareError, match="finite"):
        clamp_joint_command([np.nan] * 6, np.zeros(6), np.zeros(6), 0.002, JointLimits())


def test_status_bits_give_the_reason():
    assert stop_reason_from_status(1, 2) is None
    assert stop_reason_from_status(1 << 2, 2) is StopReason.PROTECTIVE_STOP
    assert stop_reason_from_status((1 << 6) | (1 << 7), 2) is StopReason.EMERGENCY_STOP
    assert stop_reason_from_status(1, 1) is StopReason.PROGRAM_STOPPED
    # every bit of the RTDE guide's safety_status_bits that stops the arm, one at a time
    for bit in (5, 6, 7):
        assert stop_reason_from_status(1 << bit, 2) is StopReason.EMERGENCY_STOP
    for bit in (2, 8, 9, 10):
        assert stop_reason_from_status(1 | 1 << bit, 2) is StopReason.PROTECTIVE_STOP
    for bit in (0, 1, 3, 4):  # normal, reduced, recovery, safeguard stop (the controller's own pause)
        assert stop_reason_from_status(1 << bit, 2) is None


def test_watchdog_trips_on_a_late_tick_and_on_a_stale_controller_clock():
    w = DeadlineWatchdog(deadline_s=0.02, stale_s=0.05)
    assert w.tick(0.0, 0.0) is None and w.tick(0.5, 0.002) is None  # the first step's one-off cost is spared
    w = DeadlineWatchdog(deadline_s=0.02, stale_s=0.05)
    for k in range(10):
        assert w.tick(k * 0.002, k * 0.002) is None
    assert w.tick(0.018 + 0.03, 0.02) is StopReason.LOOP_OVERRUN
    w = DeadlineWatchdog(deadline_s=0.02, stale_s=0.05)
    t = 0.0
    for k in range(40):  # controller timestamp frozen at 0.1 s
        t += 0.002
        reason = w.tick(t, 0.1)
    assert reason is StopReason.CONTROLLER_STALLED


def test_no_motion_without_a_passed_verification_and_confirmation():
    with pytest.raises(HardwareError, match="no verification"):
        require_verified(None, confirmed=True)
    with pytest.raises(HardwareError, match="clearance -3 mm"):
        require_verified({"passed": False, "reasons": "clearance -3 mm"}, confirmed=True)
    with pytest.raises(HardwareError, match="operator"):
        require_verified({"collision_free": True}, confirmed=False)
    require_verified({"collision_free": True}, confirmed=True)


def test_movej_profile_reaches_the_target_within_speed_and_acceleration():
    q0, q1 = np.zeros(6), np.array([1.0, -0.5, 0.2, 0.0, 0.3, -1.2])
    move = JointMove(q0, q1, v=1.0, a=2.0)
    t = np.arange(0.0, move.profile.duration + 0.01, 0.001)
    q = np.array([move.position(ti) for ti in t])
    v = np.diff(q, axis=0) / 0.001
    assert np.allclose(q[-1], q1) and np.abs(v).max() <= 1.0 + 1e-6
    assert np.abs(np.diff(v, axis=0) / 0.001).max() <= 2.0 * 1.01
    # closed form: a trapezoid of 1.2 rad at 1 rad/s, 2 rad/s^2 lasts D/v + v/a = 1.7 s
    assert Trapezoid(1.2, 1.0, 2.0).duration == pytest.approx(1.7)


def test_gripper_mapping_levels_and_bits():
    m = DigitalOutputMapping(output="tool", pin=1, open_opening_m=0.1)
    assert m.bit == 17 and m.level_for(0.0) is True and m.level_for(0.075) is True and m.level_for(0.1) is False
    assert m.opening_for(1 << 17) == 0.0 and m.opening_for(0) == 0.1
    with pytest.raises(InputError, match="pin = 3"):
        DigitalOutputMapping(output="tool", pin=3)
    assert within_limits(np.zeros(6), JointLimits()) and not within_limits(np.full(6, 4.0), JointLimits())


class _ScriptedClock:
    """``time.perf_counter`` and ``time.sleep`` of a machine the test controls: each reading advances the
    clock by ``tick`` s and a sleep by its argument plus ``overshoot`` s (a scheduler tick)."""

    def __init__(self, tick: float, overshoot: float):
        self.t, self.tick, self.overshoot, self.sleeps = 100.0, tick, overshoot, []

    def perf_counter(self) -> float:
        self.t += self.tick
        return self.t

    def sleep(self, s: float) -> None:
        self.sleeps.append(s)
        self.t += s + self.overshoot


@pytest.mark.parametrize("spin_s", [0.0, 0.0003, 0.002])
@pytest.mark.parametrize("overshoot", [0.0, 0.0001, 0.004])
def test_wait_until_sleeps_all_but_the_spin_and_busy_waits_exactly_to_its_slot(monkeypatch, spin_s, overshoot):
    """On a scripted clock (the scheduler cannot stretch it): the sleep gives away all but ``spin_s`` s of
    the wait, the busy-wait returns at the first reading at or past the slot, never before it; only an
    oversleep beyond the spin makes it late. (The lateness on the real clock, which depends on the machine's
    load, is measured in benchmarks/bench_rtde_loop.py.)"""
    import time

    import lfdia_drake.diagrams.hardware_loop as loop

    tick = 1e-5
    for delay in (0.002, 0.0002, -0.001):  # a wait longer than the spin, shorter, and a slot already past
        clock = _ScriptedClock(tick, overshoot)
        monkeypatch.setattr(time, "perf_counter", clock.perf_counter)
        monkeypatch.setattr(time, "sleep", clock.sleep)
        start = clock.t
        slot = start + delay
        loop.wait_until(slot, spin_s)
        monkeypatch.undo()
        if delay < 0:  # one reading to see it, one to leave the busy-wait
            assert clock.sleeps == [] and clock.t == pytest.approx(start + 2 * tick)
            continue
        sleeps = delay - tick > spin_s  # the first reading took a tick
        assert clock.sleeps == ([pytest.approx(delay - tick - spin_s)] if sleeps else [])
        late = clock.t - slot
        oversleep = max(0.0, overshoot - spin_s) if sleeps else 0.0  # what a spin cannot undo
        assert 0.0 <= late <= oversleep + tick + 1e-12, (delay, late)


def test_wait_until_on_the_real_clock_never_returns_before_its_slot():
    import time

    from lfdia_drake.diagrams.hardware_loop import wait_until

    for spin_s in (0.0, 0.0003, 0.002):
        for _ in range(20):
            slot = time.perf_counter() + 0.002
            wait_until(slot, spin_s)
            assert time.perf_counter() >= slot


def test_a_busy_waiting_fifo_loop_is_refused_while_linux_throttles_real_time_threads(monkeypatch):
    """Busy-waiting the whole period under SCHED_FIFO would be stopped 50 ms a second: refused before
    anything runs (the simulator and session are never touched)."""
    import lfdia_drake.diagrams.hardware_loop as loop

    monkeypatch.setattr(loop, "rt_throttled", lambda: True)
    with pytest.raises(InputError, match="realtime_priority = 50 with spin_s = 0.002"):
        loop.run_hardware(None, None, until=1.0, spin_s=0.002, realtime_priority=50)
    with pytest.raises(InputError, match="realtime_priority = 50 with spin_s = 0.002"):
        loop.run_hardware(None, None, until=1.0, cpu=0, realtime_priority=50)  # a core of its own busy-waits
    with pytest.raises(InputError, match="spin_s = -1"):
        loop.run_hardware(None, None, until=1.0, spin_s=-1.0)


def test_clamp_limits_in_python_floats_match_the_arrays():
    lim = JointLimits().scaled(velocity_scale=0.5)
    lo, hi, v, a = lim.arrays()
    assert lim.as_floats() == tuple(zip(lo.tolist(), hi.tolist(), v.tolist(), a.tolist()))
    assert all(type(x) is float for row in lim.as_floats() for x in row)
    assert lim == JointLimits().scaled(velocity_scale=0.5)  # the cache is not a field


def test_station_config_refuses_values_no_controller_takes():
    from lfdia_drake.diagrams.hardware_station import RtdeStationConfig

    RtdeStationConfig(deadline_s=0.04, stale_s=0.05, move_speed=3.0)  # what the tests use
    for bad, field in (({"stale_s": 0.0}, "stale_s"), ({"controller_watchdog_hz": -1.0}, "controller_watchdog_hz"),
                       ({"gain": 50.0}, "gain"), ({"lookahead_time": 0.5}, "lookahead_time"),
                       ({"deadline_s": 0.001}, "deadline_s")):
        with pytest.raises(InputError, match=f"RtdeStationConfig.{field}"):
            RtdeStationConfig(**bad)


# The RTDE guide's tables, transcribed by hand (bit / value -> description), not from ur_constants.
RTDE_SAFETY_STATUS_BITS = ("normal mode", "reduced mode", "protective stopped", "recovery mode", "safeguard stopped",
                           "system emergency stopped", "robot emergency stopped", "emergency stopped", "violation",
                           "fault", "stopped due to safety")
RTDE_RUNTIME_STATE = {0: "stopping", 1: "stopped", 2: "playing", 3: "pausing", 4: "paused", 5: "resuming"}
RTDE_ROBOT_MODE = {-1: "no controller", 0: "disconnected", 1: "confirm safety", 2: "booting", 3: "power off",
                   4: "power on", 5: "idle", 6: "backdrive", 7: "running", 8: "updating firmware"}
RTDE_SAFETY_MODE = {1: "normal", 2: "reduced", 3: "protective stop", 4: "recovery", 5: "safeguard stop",
                    6: "system emergency stop", 7: "robot emergency stop", 8: "violation", 9: "fault"}


def test_ur_constants_are_the_rtde_guides():
    from lfdia_drake.hardware.ur_constants import RobotMode, RuntimeState, SafetyMode, SafetyStatusBit

    def words(member):
        return member.name.lower().replace("_", " ")

    assert tuple(words(b) for b in sorted(SafetyStatusBit)) == RTDE_SAFETY_STATUS_BITS
    assert {int(s): words(s) for s in RuntimeState} == RTDE_RUNTIME_STATE
    assert {int(m): words(m) for m in RobotMode} == RTDE_ROBOT_MODE
    assert all(words(SafetyMode(v)) == text for v, text in RTDE_SAFETY_MODE.items())


def test_the_stand_ins_status_decodes_to_its_own_state():
    """What the simulated controller writes, the station's decoder reads back as the same stop."""
    from lfdia_drake.hardware.ur_controller import UrControllerModel
    from lfdia_drake.hardware.ur_dashboard import DashboardState, dashboard_reply
    from lfdia_drake.hardware.ur_outputs import status_values

    c, d = UrControllerModel(np.zeros(6)), DashboardState()
    v = status_values(c, d)
    assert (v["safety_status_bits"], v["robot_status_bits"], v["robot_mode"], v["runtime_state"]) == (1, 1, 7, 1)
    assert stop_reason_from_status(v["safety_status_bits"], v["runtime_state"]) is StopReason.PROGRAM_STOPPED
    c.program_running = True
    v = status_values(c, d)
    assert v["robot_status_bits"] == 0b11 and stop_reason_from_status(v["safety_status_bits"], v["runtime_state"]) is None
    c.protective_stopped = True
    v = status_values(c, d)
    assert v["safety_mode"] == 3 and dashboard_reply("safetymode", c, d) == "Safetymode: PROTECTIVE_STOP"
    assert stop_reason_from_status(v["safety_status_bits"], 2) is StopReason.PROTECTIVE_STOP
    c.emergency_stopped = True
    v = status_values(c, d)
    assert v["safety_mode"] == 7 and stop_reason_from_status(v["safety_status_bits"], 2) is StopReason.EMERGENCY_STOP
    d.brakes_released = False
    assert status_values(c, d)["robot_mode"] == 5 and dashboard_reply("robotmode", c, d) == "Robotmode: IDLE"
    d.powered = False
    assert status_values(c, d)["robot_mode"] == 3 and status_values(c, d)["robot_status_bits"] & 1 == 0


def _clamp_reference(q_cmd, q_prev, v_prev, dt, limits):
    """The clamp's bounds written out in numpy from its docstring (position, acceleration, speed, braking
    distance v <= a (sqrt(dt^2 + 2 d / a) - dt) to each limit), every bound always evaluated."""
    lo, hi, vmax, amax = limits.arrays()
    v = (np.clip(q_cmd, lo, hi) - q_prev) / dt
    v = np.clip(v, v_prev - amax * dt, v_prev + amax * dt)
    v = np.clip(v, -vmax, vmax)
    v_up = amax * (np.sqrt(dt * dt + 2.0 * np.maximum(hi - q_prev, 0.0) / amax) - dt)
    v_lo = amax * (np.sqrt(dt * dt + 2.0 * np.maximum(q_prev - lo, 0.0) / amax) - dt)
    v = np.minimum(v, np.maximum(v_up, v_prev - amax * dt))
    v = np.maximum(v, np.minimum(-v_lo, v_prev + amax * dt))
    return np.clip(q_prev + v * dt, lo, hi)


def test_clamp_matches_every_bound_evaluated_near_and_far_from_the_limits_seeded_property():
    """The clamp skips the braking bound where it cannot bind (far from both limits): the same commands as with
    every bound evaluated, bit for bit, on random states near the limits, at the threshold and far from them."""
    rng = np.random.default_rng(7)
    limits = JointLimits()
    lo, hi, vmax, amax = limits.arrays()
    for dt in (0.002, 0.01):
        threshold = vmax ** 2 / (2 * amax) + vmax * dt  # where the braking bound reaches the speed limit
        for _ in range(3000):
            near = rng.choice([0.0, 1.0, 2.0])
            room = threshold * rng.uniform(0.0, 1.0) if near == 0 else (
                threshold + rng.uniform(-1e-6, 1e-6) if near == 1 else rng.uniform(threshold, 3.0))
            q = np.where(rng.random(6) < 0.5, hi - room, lo + room)
            v = rng.uniform(-vmax, vmax)
            cmd = q + rng.normal(0.0, 0.5, 6)
            got, _, _ = clamp_joint_command(cmd, q, v, dt, limits)
            assert np.array_equal(got, _clamp_reference(cmd, q, v, dt, limits))
