"""The arm run's own verification (issue 20): each check refuses a made-up run that breaks it, by name."""

import numpy as np
import pytest

from lfdia_drake.common.errors import InputError
from lfdia_drake.diagrams.hardware_loop import HardwareRun
from lfdia_drake.diagrams.hardware_verification import ArmAcceptance, gripper_events, verify_arm_run
from lfdia_drake.diagrams.reproduction import StationRun

OPEN = 0.1
T = np.arange(0.0, 10.0, 0.01)
#: the streamed gripper signal: closed from 3 s to 7 s
PLANNED = ((T >= 3.0) & (T < 7.0)).astype(float)
IDENTITY = np.tile([1.0, 0.0, 0.0, 0.0], (len(T), 1))


def _station_run(*, offset_m=0.0, close_s=3.02, open_s=7.01, closes=True):
    path = np.c_[0.4 + 0.01 * T, np.zeros_like(T), 0.3 * np.ones_like(T)]
    tool = path + np.array([0.0, 0.0, offset_m])
    closed = (T >= close_s) & (T < open_s) if closes else np.zeros(len(T), bool)
    return StationRun(t=T, q=np.zeros((len(T), 6)), tool_positions=tool, tool_quaternions=IDENTITY,
                      commanded_positions=path, commanded_quaternions=IDENTITY, ik_ok=True,
                      gripper_opening=np.where(closed, 0.0, OPEN))


def _hw(*, ticks=5000, missed=0, stop="finished", joint_error=0.01):
    return HardwareRun(stop_reason=stop, detail="", duration_s=ticks * 0.002, ticks=ticks, sent=ticks, clamped=0,
                       missed_ticks=missed, tick_cost_s=np.zeros(ticks), tick_jitter_s=np.zeros(ticks),
                       max_tracking_error_rad=joint_error)


IN_JIG = {"workpiece_in_jig_error_m": 0.0016, "workpiece_in_jig_yaw_error_deg": 1.3, "grasped": False}


def _verify(run=None, hw=None, **kw):
    return verify_arm_run(run or _station_run(), hw or _hw(), planned_t=T, planned_gripper=PLANNED,
                          open_width_m=OPEN, **kw)


def test_a_run_that_did_what_was_planned_is_accepted():
    v = _verify(workpiece=IN_JIG)
    assert v["accepted"] and v["refused_because"] == []
    assert [e["event"] for e in v["gripper"]["measured"]] == ["close", "open"]
    assert v["gripper"]["planned"] == [{"event": "close", "t_s": pytest.approx(3.0)},
                                       {"event": "open", "t_s": pytest.approx(7.0)}]
    assert v["gripper"]["worst_offset_s"] == pytest.approx(0.02)
    assert v["workpiece"]["observed"] and v["tracking"]["tool_position_error_m"]["max"] == pytest.approx(0.0)
    assert not _verify()["workpiece"]["observed"]  # nothing measured the workpiece: not judged


def test_missed_ticks_over_the_fraction_refuse_the_run():
    """The issue's run: 11,239 of 14,875 ticks missed was reported as a success."""
    v = _verify(hw=_hw(ticks=14875, missed=11239))
    assert not v["accepted"] and v["missed_tick_fraction"] == pytest.approx(11239 / 14875)
    assert v["refused_because"] == ["timing: 11239 of 14875 ticks missed (75.6%, limit 2.0%)"]
    assert _verify(hw=_hw(ticks=1000, missed=20))["accepted"]  # 2.0 % is still within


def test_tool_far_from_the_commanded_pose_refuses_the_run():
    v = _verify(run=_station_run(offset_m=0.06))
    assert v["accepted"] is False and v["refused_because"] == [
        "tracking: tool 60.0 mm from the commanded pose at t = 0.00 s (limit 50 mm)"]
    assert v["tracking"]["tool_position_error_m"]["max"] == pytest.approx(0.06)
    tight = ArmAcceptance(max_tool_position_error_m=0.04)
    assert _verify(run=_station_run(offset_m=0.047), acceptance=tight)["refused_because"][0].startswith(
        "tracking: tool 47.0 mm")  # the "tool within 47.0 mm", under a tighter limit
    assert _verify(run=_station_run(offset_m=0.03))["accepted"]
    assert "joint 0.200 rad" in " ".join(_verify(hw=_hw(joint_error=0.2))["refused_because"])


def test_gripper_events_must_come_as_planned_and_on_time():
    late = _verify(run=_station_run(close_s=3.4))
    assert late["refused_because"] == ["gripper: close planned at 3.00 s, measured at 3.40 s "
                                       "(+0.40 s, tolerance 0.15 s)"]
    never = _verify(run=_station_run(closes=False))
    assert never["refused_because"] == ["gripper: planned close at 3.00 s not measured",
                                        "gripper: planned open at 7.00 s not measured"]


def test_workpiece_not_in_its_place_refuses_the_run():
    """The issue's dice, never grasped, 0.318 m from the jig, as the stand-in reports it."""
    v = _verify(workpiece={"workpiece_in_jig_error_m": 0.318, "workpiece_in_jig_yaw_error_deg": 0.0,
                           "grasped": False})
    assert v["refused_because"] == ["workpiece: 318.0 mm / 0.0 deg from its place in the jig "
                                    "(tolerance 5 mm / 5 deg)"]
    held = _verify(workpiece=dict(IN_JIG, grasped=True))
    assert held["refused_because"] == ["workpiece: still held by the gripper at the end"]


def test_a_stopped_run_is_refused_and_only_the_events_before_the_stop_are_expected():
    stopped = _station_run()
    keep = T < 5.0
    stopped = StationRun(t=T[keep], q=stopped.q[keep], tool_positions=stopped.tool_positions[keep],
                         tool_quaternions=IDENTITY[keep], commanded_positions=stopped.commanded_positions[keep],
                         commanded_quaternions=IDENTITY[keep], ik_ok=True, gripper_opening=stopped.gripper_opening[keep])
    v = _verify(run=stopped, hw=_hw(stop="interrupted", ticks=2500))
    assert v["refused_because"] == ["stopped: interrupted"]
    assert [e["event"] for e in v["gripper"]["planned"]] == ["close"]


def test_gripper_events_and_acceptance_limits():
    assert gripper_events([0, 1, 2, 3], [False, True, True, False]) == [{"event": "close", "t_s": 1.0},
                                                                        {"event": "open", "t_s": 3.0}]
    with pytest.raises(InputError, match="max_missed_tick_fraction = 2"):
        ArmAcceptance(max_missed_tick_fraction=2)
    with pytest.raises(InputError, match="max_tool_position_error_m = nan"):
        ArmAcceptance(max_tool_position_error_m=float("nan"))


def test_the_cli_exits_1_naming_the_reasons_of_a_refused_arm_run(capsys):
    """The issue's run as `lfdia reproduce` reports it: no longer "finished ... exit 0"."""
    from lfdia_drake.cli.reproduce_commands import _report_arm

    hw = _hw(ticks=14875, missed=11239)
    v = _verify(hw=hw, workpiece={"workpiece_in_jig_error_m": 0.318, "workpiece_in_jig_yaw_error_deg": 0.0,
                                  "grasped": False})
    hardware = dict(hw.summary(), robot_ip="127.0.0.9", max_tool_position_error_m=0.047, verification=v)
    assert _report_arm(hardware) == 1
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last == ("arm verification: REFUSED: timing: 11239 of 14875 ticks missed (75.6%, limit 2.0%); "
                    "workpiece: 318.0 mm / 0.0 deg from its place in the jig (tolerance 5 mm / 5 deg)")
    hardware["verification"] = _verify(workpiece=IN_JIG)
    assert _report_arm(hardware) == 0 and "arm verification: accepted" in capsys.readouterr().out


def test_gripper_events_after_a_deviation_count_in_order_not_on_the_plans_clock():
    from lfdia_drake.diagrams.hardware_verification import _match_gripper

    planned = [{"event": "close", "t_s": 7.8}, {"event": "open", "t_s": 21.2}]
    late = [{"event": "close", "t_s": 7.85}, {"event": "open", "t_s": 23.7}]  # the live run went round an obstacle
    assert _match_gripper(planned, late, 0.15)[1] == ["gripper: open planned at 21.20 s, measured at 23.70 s "
                                                      "(+2.50 s, tolerance 0.15 s)"]
    worst, why = _match_gripper(planned, late, 0.15, untimed_after_s=10.0)
    assert why == [] and worst == pytest.approx(0.05)  # the close, before the deviation, still on time
    worst, why = _match_gripper(planned, late[:1], 0.15, untimed_after_s=10.0)
    assert why == ["gripper: planned open (after the deviation at 10.00 s) not measured in order"]


def test_the_tool_is_judged_against_the_pose_commanded_one_latency_before():
    """A tool that is exactly where the command was 0.2 s before (the sender's buffer and servoJ's lag, by
    design) tracks perfectly, however fast it goes; the same-instant gap (v * 0.2 s) is reported, not judged.
    A real deviation on top of the latency is still refused."""
    v, latency = 0.4, 0.2  # m/s along x, s
    path = np.c_[0.4 + v * T, np.zeros_like(T), 0.3 * np.ones_like(T)]
    late = np.c_[0.4 + v * np.maximum(T - latency, 0.0), np.zeros_like(T), 0.3 * np.ones_like(T)]

    def run(tool):
        return StationRun(t=T, q=np.zeros((len(T), 6)), tool_positions=tool, tool_quaternions=IDENTITY,
                          commanded_positions=path, commanded_quaternions=IDENTITY, ik_ok=True,
                          gripper_opening=np.where(PLANNED > 0.5, 0.0, OPEN))

    hw = _hw()
    hw.timing = {"command_latency_s": latency}
    ok = _verify(run=run(late), hw=hw)
    assert ok["accepted"], ok["refused_because"]
    assert ok["tracking"]["tool_position_error_m"]["max"] < 1e-9 and ok["tracking"]["command_latency_s"] == latency
    assert ok["tracking"]["tool_position_lag_m"]["max"] == pytest.approx(v * latency)  # 80 mm, reported
    # the same run judged with no latency allowed: 80 mm off, refused
    assert not _verify(run=run(late))["accepted"]
    off = _verify(run=run(late + np.array([0.0, 0.0, 0.06])), hw=hw)
    assert off["refused_because"] == ["tracking: tool 60.0 mm from the pose commanded 0.20 s before t = 0.00 s "
                                      "(limit 50 mm)"]


def test_the_command_latency_is_the_buffer_the_ramp_and_servoj_lag():
    from lfdia_drake.diagrams.hardware_station import RtdeStationConfig

    # servoJ's first-order follower (lookahead 0.1 s at gain 300: 0.1 s; gain 600 halves it), a 2 ms cycle,
    # and with the 10 ms Diagram a 40 ms buffer and one control period of the motion generator's ramp
    assert RtdeStationConfig().command_latency_s() == pytest.approx(0.1 + 0.002)
    assert RtdeStationConfig(gain=600.0).command_latency_s() == pytest.approx(0.05 + 0.002)
    assert RtdeStationConfig(control_period=0.01).command_latency_s() == pytest.approx(0.04 + 0.01 + 0.1 + 0.002)


def test_the_joints_are_judged_against_the_joint_command_one_latency_before():
    """The Diagram's joint command, logged, 0.2 s ahead of the measured joints (0.21 s from its pose, less the
    motion generator's 10 ms ramp the logged command already had): at 1 rad/s the sender's same-instant
    0.2 rad is servoJ's and the buffer's lag, reported, not refused; 0.2 rad on top of the latency is."""
    speed, latency, ramp = 1.0, 0.21, 0.01  # rad/s, s, s
    q_cmd = np.tile(speed * T[:, None], (1, 6))
    q = np.tile(speed * np.maximum(T - (latency - ramp), 0.0)[:, None], (1, 6))

    def run(q_measured):
        r = _station_run()
        r.q, r.commanded_q = q_measured, q_cmd
        return r

    hw = _hw(joint_error=0.2)
    hw.timing = {"command_latency_s": latency, "control_period_s": ramp}
    ok = _verify(run=run(q), hw=hw)
    assert ok["accepted"], ok["refused_because"]
    assert ok["tracking"]["max_joint_error_rad"] < 1e-9 and ok["tracking"]["max_joint_lag_rad"] == 0.2
    off = _verify(run=run(q + np.r_[0.0, 0.0, 0.2, 0.0, 0.0, 0.0]), hw=hw)
    assert off["refused_because"] == ["tracking: a measured joint 0.200 rad from the joint streamed (limit 0.15 rad)"]
    # nothing logged to align with: the sender's figure is judged
    assert not _verify(hw=hw)["accepted"]
