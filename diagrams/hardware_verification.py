"""Did the arm do what was planned? The verification of a run on the UR arm (issue 20).

The simulated run's verification (:mod:`lfdia_drake.diagrams.verification`)
decides whether the arm may move; this one decides whether what the arm then
did is the task: :func:`verify_arm_run` judges the measured run against the
trajectory it was given and sets ``accepted`` with named
``refused_because`` reasons, like the simulated verification:

- the run ended because the trajectory did (stop reason ``finished``) and
  the motion generator never held its command (IK);
- tracking: the tool (FK of the measured joints) stayed within
  ``max_tool_position_error_m`` / ``max_tool_orientation_error_rad`` of the
  pose commanded ``hw.timing["command_latency_s"]`` before
  (:meth:`RtdeStationConfig.command_latency_s`: the sender's buffer, the
  motion generator's ramp, servoJ's time constant -- where the arm is
  meant to be; compared with the pose of the same instant, a tool at
  0.4 m/s would be 80 mm "off" in a run that tracked perfectly; that
  same-instant figure is reported as ``tool_position_lag_m``), and the
  measured joints within ``max_joint_error_rad`` of the joints commanded
  as long before (the Diagram's logged command; without one the sender's
  same-instant figure, also reported as ``max_joint_lag_rad``);
- timing: at most ``max_missed_tick_fraction`` of the 2 ms ticks started a
  whole period late;
- gripper: the measured gripper closed and opened as the streamed gripper
  signal did, each event within ``gripper_time_tolerance_s``;
- workpiece, where something can tell (the stand-in ``lfdia ur-sim``
  simulating it; a real cell would need a tracker): it rests in its place
  in the jig within the simulated verification's tolerances and is not
  held.

Thresholds are :class:`ArmAcceptance` (documented in docs/ur_rtde.md and
docs/formats.md); ``lfdia reproduce`` exits 1 when ``accepted`` is false.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from lfdia_drake.common import rotations as rot
from lfdia_drake.common.errors import InputError
from lfdia_drake.diagrams.verification import WORKPIECE_TOLERANCE_DEG, WORKPIECE_TOLERANCE_M

#: a gripper counts as closed when its reported opening is this far (m) below fully open
GRIPPER_CLOSED_BELOW_OPEN_M = 0.005


@dataclass(frozen=True)
class ArmAcceptance:
    """Limits of an accepted arm run (SI units; see the module docstring)."""

    max_tool_position_error_m: float = 0.05
    max_tool_orientation_error_rad: float = 0.1
    max_joint_error_rad: float = 0.15
    max_missed_tick_fraction: float = 0.02
    gripper_time_tolerance_s: float = 0.15
    workpiece_tolerance_m: float = WORKPIECE_TOLERANCE_M
    workpiece_tolerance_deg: float = WORKPIECE_TOLERANCE_DEG

    def __post_init__(self):
        for name, value in asdict(self).items():
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise InputError(f"ArmAcceptance.{name} = {value!r} must be a finite number > 0")
        if self.max_missed_tick_fraction > 1.0:
            raise InputError(f"ArmAcceptance.max_missed_tick_fraction = {self.max_missed_tick_fraction} "
                             "must be in (0, 1]")


def gripper_events(t, closed) -> list:
    """The changes of a boolean gripper signal: ``[{"event": "close"|"open", "t_s": t}]`` (t (n,) s)."""
    closed = np.asarray(closed, bool)
    idx = np.flatnonzero(closed[1:] != closed[:-1]) + 1
    return [{"event": "close" if closed[i] else "open", "t_s": float(t[i])} for i in idx]


def _match_gripper(planned: list, measured: list, tol: float, untimed_after_s: float | None = None) -> tuple:
    """(worst |offset| s or None, reasons): the measured events must be the planned ones, in order, each
    within ``tol``; a planned event after ``untimed_after_s`` (the live run deviated from the plan then, and
    its timeline with it) only in order."""
    reasons, worst = [], None
    for k, p in enumerate(planned):
        if untimed_after_s is not None and p["t_s"] > untimed_after_s:
            if k >= len(measured) or measured[k]["event"] != p["event"]:
                reasons.append(f"gripper: planned {p['event']} (after the deviation at {untimed_after_s:.2f} s) "
                               "not measured in order")
            continue
        if k >= len(measured):
            reasons.append(f"gripper: planned {p['event']} at {p['t_s']:.2f} s not measured")
            continue
        m = measured[k]
        if m["event"] != p["event"]:
            reasons.append(f"gripper: planned {p['event']} at {p['t_s']:.2f} s, measured {m['event']} "
                           f"at {m['t_s']:.2f} s")
            continue
        offset = m["t_s"] - p["t_s"]
        worst = abs(offset) if worst is None else max(worst, abs(offset))
        if abs(offset) > tol:
            reasons.append(f"gripper: {p['event']} planned at {p['t_s']:.2f} s, measured at {m['t_s']:.2f} s "
                           f"({offset:+.2f} s, tolerance {tol:g} s)")
    for m in measured[len(planned):]:
        reasons.append(f"gripper: unplanned {m['event']} measured at {m['t_s']:.2f} s")
    return worst, reasons


def command_latency(hw) -> float:
    """s the arm is meant to trail its command (``hw.timing["command_latency_s"]``, 0 if not known)."""
    return float((getattr(hw, "timing", None) or {}).get("command_latency_s") or 0.0)


def _joint_error(station_run, hw, latency: float) -> float:
    """rad: the measured joints' largest distance from the Diagram's joint command of one latency before
    (less the motion generator's ramp, which the logged command has already had), when it was logged; else
    the sender's own figure (measured vs sent at the same tick: servoJ's lag v * tau included)."""
    ramp = float((getattr(hw, "timing", None) or {}).get("control_period_s") or 0.0)
    e = station_run.joint_errors(latency_s=max(latency - ramp, 0.0)) if latency > 0.0 else None
    return float(hw.max_tracking_error_rad) if e is None or not len(e) else float(e.max())


def _tracking(station_run, hw, a: ArmAcceptance) -> tuple:
    latency = command_latency(hw)
    dp, dq = station_run.tracking_errors(latency_s=latency)
    lag, _ = station_run.tracking_errors() if latency > 0.0 else (dp, dq)
    stats = (lambda a_: {"p50": float(np.percentile(a_, 50)), "p95": float(np.percentile(a_, 95)),
                         "max": float(a_.max())} if len(a_) else {"p50": None, "p95": None, "max": None})
    joint = _joint_error(station_run, hw, latency)
    tracking = {"tool_position_error_m": stats(dp), "tool_orientation_error_rad": stats(dq),
                "max_joint_error_rad": joint, "command_latency_s": latency, "tool_position_lag_m": stats(lag),
                "max_joint_lag_rad": float(hw.max_tracking_error_rad)}
    reasons = []
    if len(dp) and dp.max() > a.max_tool_position_error_m:
        i = int(np.argmax(dp))
        pose = f"the pose commanded {latency:.2f} s before" if latency > 0.0 else "the commanded pose at"
        reasons.append(f"tracking: tool {dp[i] * 1e3:.1f} mm from {pose} t = {station_run.t[i]:.2f} s "
                       f"(limit {a.max_tool_position_error_m * 1e3:g} mm)")
    if len(dq) and dq.max() > a.max_tool_orientation_error_rad:
        reasons.append(f"tracking: tool orientation {np.degrees(dq.max()):.1f} deg from the commanded pose "
                       f"(limit {np.degrees(a.max_tool_orientation_error_rad):.1f} deg)")
    if joint > a.max_joint_error_rad:
        reasons.append(f"tracking: a measured joint {joint:.3f} rad from the joint streamed "
                       f"(limit {a.max_joint_error_rad:g} rad)")
    return tracking, reasons


def _workpiece(workpiece, a: ArmAcceptance) -> tuple:
    if workpiece is None:
        return {"observed": False}, []
    out = {"observed": True, "in_jig_error_m": workpiece["workpiece_in_jig_error_m"],
           "in_jig_yaw_error_deg": workpiece["workpiece_in_jig_yaw_error_deg"],
           "grasped": bool(workpiece["grasped"]), "p": workpiece.get("p"), "q": workpiece.get("q"),
           "source": workpiece.get("source", "stand-in")}
    reasons = []
    if out["in_jig_error_m"] > a.workpiece_tolerance_m or out["in_jig_yaw_error_deg"] > a.workpiece_tolerance_deg:
        reasons.append(f"workpiece: {out['in_jig_error_m'] * 1e3:.1f} mm / {out['in_jig_yaw_error_deg']:.1f} deg "
                       f"from its place in the jig (tolerance {a.workpiece_tolerance_m * 1e3:g} mm / "
                       f"{a.workpiece_tolerance_deg:g} deg)")
    if out["grasped"]:
        reasons.append("workpiece: still held by the gripper at the end")
    return out, reasons


def verify_arm_run(station_run, hw, *, planned_t, planned_gripper, open_width_m: float,
                   acceptance: ArmAcceptance | None = None, workpiece: dict | None = None,
                   clearance: dict | None = None, deviated_at_s: float | None = None) -> dict:
    """The verification of an arm run (``hardware.verification`` in report.json).

    ``station_run`` the :class:`~lfdia_drake.diagrams.reproduction.StationRun`
    of :func:`~lfdia_drake.diagrams.hardware_reproduction.run_on_rtde`, ``hw``
    its :class:`~lfdia_drake.diagrams.hardware_loop.HardwareRun`;
    ``planned_t`` (n,) s (from the trajectory's start) and ``planned_gripper``
    (n,) the gripper signal streamed (1 = closed; None: never closed);
    ``open_width_m`` the gripper's open width; ``workpiece`` where the
    workpiece ended, if something measured it (keys
    ``workpiece_in_jig_error_m``, ``workpiece_in_jig_yaw_error_deg``,
    ``grasped``, as the stand-in's ``lfdia state`` reports them);
    ``deviated_at_s``: when the live run deviated from the verified plan (a
    tracked object moved): later gripper events are checked in order only;
    ``clearance``: the measured joints' whole-arm clearance
    (:func:`~lfdia_drake.diagrams.verification.clearance_along`, against the
    tracked poses of the time in a tracked run), refused when <= 0.
    """
    a = acceptance or ArmAcceptance()
    reasons = []
    if hw.stop_reason != "finished":
        reasons.append(f"stopped: {hw.stop_reason}" + (f" ({hw.detail})" if hw.detail else ""))
    if not station_run.ik_ok:
        reasons.append("ik: the motion generator held its command (no IK solution on the path)")
    tracking, why = _tracking(station_run, hw, a)
    reasons += why
    missed = hw.missed_ticks / hw.ticks if hw.ticks else 0.0
    if missed > a.max_missed_tick_fraction:
        reasons.append(f"timing: {hw.missed_ticks} of {hw.ticks} ticks missed ({missed:.1%}, limit "
                       f"{a.max_missed_tick_fraction:.1%})")
    planned_t = np.asarray(planned_t, float)
    signal = np.zeros(len(planned_t)) if planned_gripper is None else np.asarray(planned_gripper, float)
    end = float(station_run.t[-1]) if len(station_run.t) else 0.0
    planned = [e for e in gripper_events(planned_t, signal > 0.5) if e["t_s"] <= end]
    opening = station_run.gripper_opening
    measured = [] if opening is None else gripper_events(station_run.t,
                                                         opening < open_width_m - GRIPPER_CLOSED_BELOW_OPEN_M)
    if deviated_at_s is not None:  # the run left the plan: what came after is not on the plan's clock
        planned = [e for e in gripper_events(planned_t, signal > 0.5)]
    worst, why = _match_gripper(planned, measured, a.gripper_time_tolerance_s, untimed_after_s=deviated_at_s)
    reasons += why
    wp, why = _workpiece(workpiece, a)
    reasons += why
    out = {"accepted": not reasons, "refused_because": reasons, "limits": asdict(a), "tracking": tracking,
           "missed_tick_fraction": missed,
           "gripper": {"planned": planned, "measured": measured, "worst_offset_s": worst},
           "workpiece": wp}
    if clearance is not None:
        c = clearance["min_clearance_m"]
        at = clearance.get("at")
        out["clearance"] = {"min_clearance_m": c, "against": clearance["against"],
                            "t_s": None if at is None or not len(station_run.t) else float(station_run.t[at])}
        if not c > 0.0:
            reasons.append(f"clearance: the measured arm came {c * 1e3:.1f} mm from the scene (against the "
                           f"{clearance['against']})")
            out["accepted"] = False
    return out
