"""The live run on the arm, checked against the verified simulated run (issue 18, item 1).

The simulated closed loop, verified, is the gate before the arm moves. On
the arm the same Diagram runs again, and :class:`VerifiedPathMonitor`
checks it every control step:

- while no tracked object has moved from where the verified run saw it,
  the measured tool (FK of ``ur5e.position_measured``, tool frame "tcp")
  must stay within ``tube_m`` (default 20 mm) of the verified run's tool
  path (the polyline of FK of its measured joints); leaving the tube stops
  the arm (:attr:`StopReason.TUBE_EXIT`);
- once a tracked object has moved (more than ``moved_m`` / ``moved_rad``),
  the path may leave the tube (goals follow the objects, fields follow the
  obstacles): instead the exact whole-arm clearance
  (:meth:`CollisionModel.clearance`, SceneGraph signed distances, with the
  tracked obstacles moved in the model) is computed for the arm's
  predicted configurations, every ``clearance_every`` steps; below
  ``margin_m`` the arm is stopped (:attr:`StopReason.CLEARANCE`). Tracked
  obstacles are the task objects' ``<name>_pose`` inputs and the coupling's
  superquadrics on ``shape_poses`` (``shape_names``, the field's order);
  a superquadric and a dynamic object of the same name are one obstacle.
  The workpiece counts until the gripper first closes on it (the
  ``gripper_state`` input below ``closed_below_m``): then it moves because
  the arm carries it.

  The prediction, when only goals moved (the workpiece, the assembly
  point): from the measured joints, the verified run's joint motion over
  the next ``horizon_s`` (q(h) = q_measured + q_verified(t + h) -
  q_verified(t), t the Diagram's time, the same clock in both runs),
  clipped to the joint limits: the arm goes on as planned from where it
  is. A goal that moved shifts the live path gradually, and each check
  re-anchors at the measured joints; the verified motion carries the
  field's avoidance of the known obstacles (extrapolating the measured
  velocity over a second instead ran the approaches through the bench).

  When an obstacle moved, the verified motion is not what the arm will do
  (the field now reacts to the obstacle where it is; the verified path may
  run through it): the check is then whether the arm can still stop short
  of it, the braking motion a stop now would give. From the measured
  joints q and velocities v: each joint goes on at v for ``reaction_s``
  (the time to the next check, the sender's buffer and servoJ's lag), then
  decelerates at ``stop_deceleration`` (servoStop's) to rest; the
  clearance at those configurations, less the distance the obstacle
  covers at its tracked speed within the same time, must stay above
  ``margin_m``. A field that keeps the arm clear passes; one that lets it
  close in on the obstacle is stopped before contact.

  The obstacle moves in real time, the Diagram's clock does not: a
  Diagram late on a loaded machine pauses the playback (the arm holds)
  while the tracked obstacle goes on. So its speed is measured on the
  wall clock (``clock``) between two checks, and its travel counts the
  wall time the checks currently take beyond the Diagram's time besides
  the stopping time (the Diagram's clock would make a block lifted at
  0.1 m/s look three times as fast to a Diagram at a third of real time).
  The arm's braking itself stays on the Diagram's clock: the arm moves
  only as the playback does.

A stop goes through :meth:`RtdeSession.stop` (servoStop, latched, the
reason reported as the run's stop reason); what the monitor saw is
:meth:`VerifiedPathMonitor.report` (``hardware.monitor`` in report.json).
"""

from __future__ import annotations

import time

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem

from lfdia_drake.common import rotations as rot
from lfdia_drake.common.errors import InputError
from lfdia_drake.common.values import check_positive
from lfdia_drake.hardware.safety import JointLimits, StopReason

#: default tube radius around the verified tool path, m
TUBE_M = 0.02


def polyline_distance(p, path) -> float:
    """Distance (m) from point ``p`` (3,) to the polyline through ``path`` (n, 3) m (n >= 1)."""
    path = np.asarray(path, float)
    if len(path) == 1:
        return float(np.linalg.norm(p - path[0]))
    a, b = path[:-1], path[1:]
    ab = b - a
    den = np.einsum("ij,ij->i", ab, ab)
    s = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.where(den > 0, den, 1.0), 0.0, 1.0)
    return float(np.sqrt(np.min(np.sum((a + s[:, None] * ab - p) ** 2, axis=1))))


def verified_tool_path(kinematics, q, *, frame: str = "tcp", min_step_m: float = 0.001) -> np.ndarray:
    """The verified run's tool path: FK of its joints ``q`` (n, 6) rad, points closer than ``min_step_m`` dropped."""
    pts = [kinematics.fk(qi, frame).translation() for qi in np.asarray(q, float)]
    keep = [pts[0]]
    for p in pts[1:]:
        if np.linalg.norm(p - keep[-1]) >= min_step_m:
            keep.append(p)
    if np.linalg.norm(pts[-1] - keep[-1]) > 0:
        keep.append(pts[-1])
    return np.array(keep)


class VerifiedPathMonitor(LeafSystem):
    """Inputs ``position_measured`` and ``velocity_estimated`` (6 each; rad, rad/s) and one
    ``<name>_pose`` (7: p m, q wxyz) per tracked object; no outputs, it stops the session.

    ``verified_path`` (n, 3) m: the verified tool path; ``verified_poses``
    ``{name: (p, q)}`` where the verified run had the tracked objects;
    ``collision``: a :class:`~lfdia_drake.robot.collision.CollisionModel`
    (its dynamic objects are moved to the tracked poses of the same name)
    or None (no clearance check). ``clock``: the wall clock (s) a moving obstacle's speed is measured
    on, called once per clearance check (tests script it).
    """

    def __init__(self, kinematics, verified_path, session, *, period: float, tube_m: float = TUBE_M,
                 tracked=(), verified_poses=None, collision=None, margin_m: float = 0.0, horizon_s: float = 1.0,
                 horizon_samples: int = 6, clearance_every: int = 5, moved_m: float = 0.005,
                 moved_rad: float = 0.035, limits: JointLimits | None = None, verified_t=None, verified_q=None,
                 shape_names=(), goal_names=("workpiece", "assembly_point"), reaction_s: float = 0.25,
                 stop_deceleration: float = 4.0, carried=None, closed_below_m: float | None = None,
                 clock=time.monotonic):
        super().__init__()
        check_positive(tube_m, name="tube_m (--arm-tube-m)")
        if not (np.isfinite(margin_m) and margin_m >= 0.0):
            raise InputError(f"margin_m (--arm-clearance-margin-m) = {margin_m} must be a finite number >= 0 m")
        self._kin, self._path, self.session = kinematics, np.asarray(verified_path, float), session
        self.tube_m, self.margin_m = float(tube_m), float(margin_m)
        self._collision, self._every = collision, max(1, int(clearance_every))
        self._horizon = np.linspace(0.0, horizon_s, max(2, int(horizon_samples)))
        self._moved_m, self._moved_rad = moved_m, moved_rad
        self._verified = {k: (np.asarray(p, float), np.asarray(q, float)) for k, (p, q) in
                          (verified_poses or {}).items()}
        lo, hi, _, _ = (limits or JointLimits()).arrays()
        self._lo, self._hi = lo, hi
        self._q = self.DeclareVectorInputPort("position_measured", 6)
        self._v = self.DeclareVectorInputPort("velocity_estimated", 6)
        self._tracked = {name: self.DeclareVectorInputPort(f"{name}_pose", 7) for name in tracked}
        self.shape_names = list(shape_names)
        self._shapes = self.DeclareVectorInputPort("shape_poses", 7 * len(self.shape_names)) \
            if self.shape_names else None
        self._goals = set(goal_names)
        self.reaction_s, self.stop_deceleration = float(reaction_s), check_positive(
            stop_deceleration, name="stop_deceleration")
        self._clock = clock
        self._last_seen = {}  # obstacle name -> (wall s, p (3,) m) at the previous clearance check
        self._last_check = None  # (Diagram s, wall s) of the previous clearance check
        self.max_check_lag_s = 0.0  # the most wall time a check interval took beyond the Diagram's (s)
        # the carried workpiece (a CarriedClearance at the TCP) counts against moved obstacles while the
        # measured gripper opening is below closed_below_m
        self._carried, self._closed_below = carried, closed_below_m
        self._gripper = self.DeclareVectorInputPort("gripper_state", 2) if closed_below_m is not None else None
        self._grasped = False  # once the gripper closed on the workpiece, where it goes is the arm's doing
        self.events: list[dict] = []  # each tracked object's first move: when, from where, how far
        self.max_moved_m: dict[str, float] = {}
        self.tube_suspended_at_s = None
        self._vt = None if verified_t is None else np.asarray(verified_t, float)
        self._vq = None if verified_q is None else np.asarray(verified_q, float)
        self.DeclarePeriodicPublishEvent(period, 0.0, self._check)
        self.steps, self.max_tube_m, self.min_clearance_m = 0, 0.0, np.inf
        self.max_deviation_m = 0.0  # the largest distance from the verified path, also after a move (m)
        self.min_clearance_at = None  # (t s, between what) of the smallest predicted clearance
        self.moved: list[str] = []
        self.clearance_checks = 0

    def tracked_poses(self, context) -> dict:
        """name -> pose (7: p m, q wxyz) of every tracked object and superquadric whose input has a value."""
        out = {name: port.Eval(context) for name, port in self._tracked.items() if port.HasValue(context)}
        if self._shapes is not None and self._shapes.HasValue(context):
            x = self._shapes.Eval(context)
            out.update({name: x[7 * i:7 * i + 7] for i, name in enumerate(self.shape_names)})
        return out

    def _moved_objects(self, context) -> list:
        out = []
        self._grasped = self._grasped or self._carrying(context)
        for name, x in self.tracked_poses(context).items():
            if name not in self._verified or (name == "workpiece" and self._grasped):
                continue
            p0, q0 = self._verified[name]
            d = float(np.linalg.norm(x[:3] - p0))
            self.max_moved_m[name] = max(self.max_moved_m.get(name, 0.0), d)
            if d > self._moved_m or rot.angle_between(x[3:], q0) > self._moved_rad:
                out.append(name)
                if name not in self.moved:
                    self.events.append({"name": name, "t_s": float(context.get_time()), "from_p": p0.tolist(),
                                        "to_p": x[:3].tolist(), "distance_m": d,
                                        "kind": "goal" if name in self._goals else "obstacle"})
        return out

    def _check(self, context):
        s = self.session
        if not s.armed or s.stop_reason is not None:
            return EventStatus.DidNothing()
        self.steps += 1
        q = self._q.Eval(context)
        moved = self._moved_objects(context)
        t = context.get_time()
        for name in moved:
            if name not in self.moved:
                self.moved.append(name)
                if self.tube_suspended_at_s is None:
                    self.tube_suspended_at_s = float(t)
        d = polyline_distance(self._kin.fk(q, "tcp").translation(), self._path)
        self.max_deviation_m = max(self.max_deviation_m, d)
        if not self.moved:
            self.max_tube_m = max(self.max_tube_m, d)
            if d > self.tube_m:
                s.stop(StopReason.TUBE_EXIT, detail=f"at t = {t:.2f} s the tool was {d * 1e3:.1f} mm from the "
                                                    f"verified path (tube {self.tube_m * 1e3:g} mm), no tracked "
                                                    "object moved")
            return EventStatus.Succeeded()
        if self._collision is not None and self.steps % self._every == 0:
            self._clearance(context, q, t)
        return EventStatus.Succeeded()

    def _clearance(self, context, q, t) -> None:
        model = self._collision
        present = set(model.dynamic_objects)
        poses = self.tracked_poses(context)
        travel = {}  # how far each moved obstacle may come within the prediction's time (m)
        obstacles = [n for n in self.moved if n not in self._goals]
        wall = float(self._clock())
        lag = self._check_lag(t, wall)
        for name in self.moved:
            x = poses[name]
            if name in present:
                model.move_dynamic_object(name, x[:3], x[3:])
            if name in obstacles:
                last = self._last_seen.get(name)
                if last is not None and wall > last[0]:
                    speed = float(np.linalg.norm(x[:3] - last[1])) / (wall - last[0])  # m/s of real time
                    travel[name] = speed * (self.stopping_time(context) + lag)
                self._last_seen[name] = (wall, x[:3].copy())
        configs = self.predicted_stop(context, q) if obstacles else self.predicted(context, q)
        worst, what_ = min((self._arm_clearance(qp, travel) for qp in configs), default=(np.inf, "arm"))
        if self._carried is not None and self._carrying(context) and obstacles:
            for name in obstacles:
                if name in self._carried.names:
                    d = min(self._carried.distance(self._kin.fk(qp, "tcp"), {name: (poses[name][:3], poses[name][3:])})
                            for qp in configs) - travel.get(name, 0.0)
                    worst, what_ = min((worst, what_), (d, f"carried workpiece (to {name})"))
        self.clearance_checks += 1
        if worst < self.min_clearance_m:
            self.min_clearance_at = (float(t), what_)
        self.min_clearance_m = min(self.min_clearance_m, worst)
        if worst < self.margin_m:
            what = (f"the {what_} stopping now (reaction {self.reaction_s:g} s, then {self.stop_deceleration:g} "
                    f"rad/s^2) would come within {worst * 1e3:.1f} mm (a moving obstacle's own travel "
                    "included)" if obstacles else
                    f"predicted arm clearance {worst * 1e3:.1f} mm over the next {self._horizon[-1]:g} s")
            self.session.stop(StopReason.CLEARANCE,
                              detail=f"at t = {t:.2f} s after {', '.join(self.moved)} moved: {what} (margin "
                                     f"{self.margin_m * 1e3:g} mm)")

    def _check_lag(self, t: float, wall: float) -> float:
        """s of wall time the last check interval took beyond its Diagram time (0 for a Diagram keeping real
        time): the obstacle's extra travel before the next check can stop the arm."""
        last, self._last_check = self._last_check, (t, wall)
        if last is None:
            return 0.0
        lag = max(0.0, (wall - last[1]) - (t - last[0]))
        self.max_check_lag_s = max(self.max_check_lag_s, lag)
        return lag

    def _arm_clearance(self, q, travel: dict) -> tuple:
        """``(m, what)``: the arm's clearance at ``q`` (to a moving obstacle less the distance it may come,
        ``travel``) and between which geometries."""
        model = self._collision
        if not hasattr(model, "closest_pairs"):
            return model.clearance(q), "arm"
        out = (np.inf, "arm")
        for a, b, d in model.closest_pairs(q, max_distance=0.25):
            moving = [n for n in travel if f"dynamic::{n}" in (a, b)]
            out = min(out, (d - (travel[moving[0]] if moving else 0.0), f"arm ({a} to {b})"))
        return out

    def _carrying(self, context) -> bool:
        if self._gripper is None or not self._gripper.HasValue(context) or self._closed_below is None:
            return False
        return bool(self._gripper.Eval(context)[0] < self._closed_below)

    def stopping_time(self, context) -> float:
        """s from now to rest for a stop decided at the next check: the reaction, then the braking."""
        v = np.abs(self._v.Eval(context))
        return self.reaction_s + float(v.max()) / self.stop_deceleration

    def predicted_stop(self, context, q) -> list:
        """The configurations (rad) of a stop decided at the next check (see the module docstring)."""
        v = self._v.Eval(context)
        a = self.stop_deceleration
        t_brake = np.abs(v) / a
        out = []
        for h in np.linspace(0.0, self.stopping_time(context), len(self._horizon)):
            go = min(h, self.reaction_s)
            b = np.minimum(max(h - self.reaction_s, 0.0), t_brake)
            out.append(np.clip(q + v * go + v * b - 0.5 * a * np.sign(v) * b ** 2, self._lo, self._hi))
        return out

    def predicted(self, context, q) -> list:
        """The arm's predicted configurations (rad) over the horizon; see the module docstring."""
        if self._vq is None:
            v = self._v.Eval(context)
            return [np.clip(q + v * h, self._lo, self._hi) for h in self._horizon]
        t = context.get_time()
        at = (lambda tt: np.array([np.interp(tt, self._vt, self._vq[:, j]) for j in range(6)]))
        now = at(t)
        return [np.clip(q + at(t + h) - now, self._lo, self._hi) for h in self._horizon]

    def report(self) -> dict:
        """What the monitor saw: tube radius and largest distance from the verified path (m) while nothing
        moved, the tracked objects that moved (the run deviated from the verified plan because of them),
        clearance checks, the smallest predicted clearance (m, None without a check) and the most wall time a
        check interval took beyond the Diagram's (``max_check_lag_s``, s: how late the Diagram ran)."""
        return {"tube_m": self.tube_m, "max_distance_from_verified_path_m": self.max_tube_m,
                "steps": self.steps, "moved": list(self.moved), "deviated_from_verified_plan": bool(self.moved),
                "max_distance_from_verified_path_whole_run_m": self.max_deviation_m,
                "moves": list(self.events), "max_moved_m": dict(self.max_moved_m),
                "tube_suspended_at_s": self.tube_suspended_at_s,
                "prediction": "braking" if any(n not in self._goals for n in self.moved) else
                ("verified motion" if self.moved else None),
                "clearance_checks": self.clearance_checks, "margin_m": self.margin_m,
                "max_check_lag_s": self.max_check_lag_s,
                "min_predicted_clearance_m": None if not np.isfinite(self.min_clearance_m)
                else float(self.min_clearance_m),
                "min_predicted_clearance_at": None if self.min_clearance_at is None else
                {"t_s": self.min_clearance_at[0], "between": self.min_clearance_at[1]}}


def deviation_report(monitor: dict, stop_reason: str | None = None) -> dict:
    """``hardware.deviation`` of report.json: did the live run deviate from the verified plan, and why.

    From :meth:`VerifiedPathMonitor.report` (``monitor``): each tracked object that moved (name, kind
    goal/obstacle, when (s of the Diagram's clock), from where to where (m), how far at most), the largest
    distance from the verified path while the tube applied, when and why the tube check was suspended and
    what replaced it (the predicted clearance, its smallest value), and the run's stop reason."""
    moves = monitor.get("moves", [])
    deviated = bool(monitor.get("deviated_from_verified_plan"))
    if deviated:
        first = moves[0] if moves else {"name": ", ".join(monitor.get("moved", [])), "t_s": None}
        why = (f"tracked {first.get('kind', 'object')} {first['name']} moved "
               f"{monitor.get('max_moved_m', {}).get(first['name'], 0.0) * 1e3:.0f} mm from where the verified run "
               f"had it" + (f" at t = {first['t_s']:.2f} s" if first.get("t_s") is not None else "") +
               ("; goals follow the objects, fields the obstacles, so the path left the verified one"))
        tube = (f"suspended at t = {monitor.get('tube_suspended_at_s', 0.0):.2f} s because "
                f"{', '.join(monitor.get('moved', []))} moved; replaced by the predicted exact arm clearance "
                f"({monitor.get('prediction')}) against the tracked poses, margin {monitor.get('margin_m', 0.0) * 1e3:g} mm")
    else:
        why, tube = None, f"applied throughout ({monitor.get('tube_m', TUBE_M) * 1e3:g} mm)"
    return {"deviated_from_verified_plan": deviated, "why": why, "moved": [
        {**m, "max_distance_m": monitor.get("max_moved_m", {}).get(m["name"])} for m in moves],
        "max_distance_from_verified_path_m": monitor.get("max_distance_from_verified_path_m"),
        "max_distance_from_verified_path_after_move_m": monitor.get("max_distance_from_verified_path_whole_run_m")
        if deviated else None,
        "tube_check": tube, "tube_suspended_at_s": monitor.get("tube_suspended_at_s"),
        "clearance_checks": monitor.get("clearance_checks", 0),
        "min_predicted_clearance_m": monitor.get("min_predicted_clearance_m"), "stop_reason": stop_reason}
