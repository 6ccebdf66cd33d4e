"""UR5e kinematics: DH forward kinematics, closed-form IK, plant FK, Drake IK.

Frames (monogram notation): W world (scene), B the arm's base (UR DH frame
0, ``ur5e::base_link``), F the tool flange (DH frame 6, ``ur5e::tool0``),
T a tool frame: "flange" (T = F), "tcp" (``rg6::tcp``, between the finger
pads) or "workpiece" (F translated by the scenario's ``workpiece_offset``,
thesis Section 6.2). Joint positions q are (6,) in rad, in the order
shoulder_pan, shoulder_lift, elbow, wrist_1, wrist_2, wrist_3.

The closed form is the PyPI package ``ur-analytic-ik`` (all up to 8
branches, angles in (-pi, pi]), called with a rolled flange frame to avoid a
degenerate case of its wrist formula (see :func:`closed_form_ik`); the
tests check it against the DH FK and our plant's FK. :class:`RobotKinematics` wraps a MultibodyPlant
context for FK, world-frame closed-form IK and Drake's
``InverseKinematics`` with a clearance (minimum distance) constraint.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from lfdia_drake.common.errors import InputError, KinematicsError

#: UR5e DH table (m, rad): d, a, alpha of joints 1..6.
DH_D = np.array([0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996])
DH_A = np.array([0.0, -0.425, -0.3922, 0.0, 0.0, 0.0])
DH_ALPHA = np.array([math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0])
#: Joint position limits (rad): +-2 pi, elbow +-pi.
JOINT_LOWER = np.array([-2 * math.pi, -2 * math.pi, -math.pi, -2 * math.pi, -2 * math.pi, -2 * math.pi])
JOINT_UPPER = -JOINT_LOWER
#: Joint speed limits (rad/s): 180 deg/s on every UR5e joint (datasheet).
JOINT_VELOCITY_LIMIT = np.full(6, math.pi)
ARM_JOINTS = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
FLANGE_FRAME = "tool0"  # in the robot's model instance
TCP_FRAME = "tcp"  # in the gripper's model instance
# Slack (m or rad) when re-checking a Drake IK answer: the solvers meet
# active constraints to their feasibility tolerance (about 1e-6), so an
# answer on the tolerance boundary may exceed it by ~1e-7.
_FEASIBILITY_SLACK = 1e-6


def dh_link_frames(q) -> np.ndarray:
    """X_BL of the DH frames L = 0..6 (0: base, 6: flange), (..., 6) rad -> (..., 7, 4, 4).

    Independent of Drake: used to check the plant and the closed form, and
    by the HAP broad phase for many configurations at once.
    """
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (6,):
        raise InputError(f"q must have shape (..., 6); got {q.shape}")
    batch = q.shape[:-1]
    out = np.empty(batch + (7, 4, 4))
    X = np.broadcast_to(np.eye(4), batch + (4, 4)).copy()
    out[..., 0, :, :] = X
    ca, sa = np.cos(DH_ALPHA), np.sin(DH_ALPHA)
    for i in range(6):
        ct, st = np.cos(q[..., i]), np.sin(q[..., i])
        T = np.zeros(batch + (4, 4))
        T[..., 0, 0], T[..., 0, 1], T[..., 0, 2], T[..., 0, 3] = ct, -st * ca[i], st * sa[i], DH_A[i] * ct
        T[..., 1, 0], T[..., 1, 1], T[..., 1, 2], T[..., 1, 3] = st, ct * ca[i], -ct * sa[i], DH_A[i] * st
        T[..., 2, 1], T[..., 2, 2], T[..., 2, 3], T[..., 3, 3] = sa[i], ca[i], DH_D[i], 1.0
        X = X @ T
        out[..., i + 1, :, :] = X
    return out


def dh_forward_kinematics(q) -> np.ndarray:
    """Flange pose X_BF from the DH table, (..., 6) rad -> (..., 4, 4) (the last of :func:`dh_link_frames`)."""
    return dh_link_frames(q)[..., 6, :, :]


def configuration_branch(q) -> np.ndarray:
    """Closed-form IK branch of UR configurations, (..., 6) rad -> (...,) int in 0..7 (-1 for NaN rows).

    The UR's eight branches are the three binary choices of the closed form:
    shoulder (the two pan angles q1 = phi + pi/2 +- acos(d4 / r), phi the
    azimuth of the wrist centre p_B5 = p_BF - d6 z_BF, r its distance from
    the base axis), elbow (sign of q3) and wrist (sign of sin q5). The id is
    4 shoulder + 2 elbow + wrist, from the configuration alone (DH forward
    kinematics), so it names the branch a continuous motion stays on: it
    changes only through a singularity (wrist centre on the base axis,
    stretched elbow, q5 = 0 or pi) or by a jump.
    """
    q = np.asarray(q, dtype=float)
    bad = ~np.all(np.isfinite(q), axis=-1)
    q = np.where(bad[..., None], 0.0, q)
    X = dh_forward_kinematics(q)
    p5 = X[..., :3, 3] - DH_D[5] * X[..., :3, 2]
    phi = np.arctan2(p5[..., 1], p5[..., 0])
    shoulder = wrap_to_pi(q[..., 0] - phi - 0.5 * math.pi) >= 0.0
    elbow = np.sin(q[..., 2]) >= 0.0
    wrist = np.sin(q[..., 4]) >= 0.0
    ids = 4 * shoulder.astype(np.int64) + 2 * elbow + wrist
    return np.where(bad, -1, ids)


def _roll(delta: float) -> np.ndarray:
    c, s = math.cos(delta), math.sin(delta)
    M = np.eye(4)
    M[:2, :2] = [[c, -s], [s, c]]
    return M


# ur-analytic-ik's wrist formula, theta234 = atan2(c5 c6 r31 - s6 A, c5 c6 A
# + s6 r31), degenerates (atan2 of rounding noise) when cos(theta5) = 0 and
# sin(theta6) = 0, e.g. a tool pointing straight down with axis-aligned
# flange axes, which drops valid branches at ordinary poses. Solving for the
# flange turned about its own z axis by delta (X_BF Rz(delta)) shifts only
# theta6 by delta and moves the degenerate set away from such poses; a
# second roll is tried when the first gives fewer than 8 branches.
_ROLLS = (math.sqrt(2.0) - 1.0, 1.0 - math.sqrt(3.0))
_ROLL_M = tuple(_roll(d) for d in _ROLLS)


def closed_form_ik(X_BF) -> np.ndarray:
    """All closed-form UR5e IK branches for a flange pose in the base frame.

    Parameters
    ----------
    X_BF : (4, 4) array or RigidTransform
        Pose of the flange F in the base frame B (m).

    Returns
    -------
    (k, 6) array, k in 0..8
        Joint positions in (-pi, pi], each with FK equal to X_BF within
        1e-9 per matrix entry (the package's own check); k = 0 for
        unreachable poses (never an exception). At singular poses
        (wrist_2 = 0, stretched elbow, wrist centre on the shoulder axis)
        the coinciding branches are returned once.
    """
    rows = closed_form_ik_rows(_as_matrix(X_BF))
    return np.array(rows) if rows else np.empty((0, 6))


_UR5E = None  # ur_analytic_ik.ur5e, imported at the first IK


def closed_form_ik_rows(M: np.ndarray) -> list:
    """:func:`closed_form_ik` of a (4, 4) array as a list of k lists of 6 floats (rad): the same
    numbers, without the array operations a control step per period cannot afford (issue 24)."""
    global _UR5E
    if _UR5E is None:
        from ur_analytic_ik import ur5e

        _UR5E = ur5e
    best = None
    for delta, R in zip(_ROLLS, _ROLL_M):
        sols = _UR5E.inverse_kinematics(np.ascontiguousarray(M @ R))
        if best is None or len(sols) > len(best[1]):
            best = (delta, sols)
        if len(sols) == 8:
            break
    delta, sols = best
    rows = [s.tolist() for s in sols]
    for r in rows:  # undo the roll on theta6, back into (-pi, pi]
        q6 = r[5] - delta
        if q6 <= -math.pi:
            q6 += 2 * math.pi
        if q6 > math.pi:
            q6 -= 2 * math.pi
        r[5] = q6
    return rows


def wrap_to_pi(q) -> np.ndarray:
    """Angles mapped to (-pi, pi]."""
    q = np.asarray(q, dtype=float)
    return -np.remainder(-q + math.pi, 2 * math.pi) + math.pi


def equivalent_configurations(q, lower=JOINT_LOWER, upper=JOINT_UPPER) -> np.ndarray:
    """All 2 pi shifts of ``q`` (6,) inside [lower, upper], shape (m, 6)."""
    q = np.asarray(q, dtype=float)
    options = []
    for qi, lo, hi in zip(q, lower, upper):
        k = np.arange(math.ceil((lo - qi) / (2 * math.pi) - 1e-12), math.floor((hi - qi) / (2 * math.pi) + 1e-12) + 1)
        options.append(qi + 2 * math.pi * k)
    if any(len(o) == 0 for o in options):
        return np.empty((0, 6))
    grid = np.meshgrid(*options, indexing="ij")
    return np.stack([g.ravel() for g in grid], axis=-1)


def nearest_equivalent(q, q_ref, lower=JOINT_LOWER, upper=JOINT_UPPER) -> np.ndarray:
    """The 2 pi shift of ``q`` inside the limits closest to ``q_ref``, joint by joint."""
    q = np.asarray(q, dtype=float)
    q_ref = np.asarray(q_ref, dtype=float)
    out = q_ref + wrap_to_pi(q - q_ref)
    # shift back inside the limits where the nearest copy lies outside (in place: this
    # runs on every branch at every control step)
    out[out > upper] -= 2 * math.pi
    out[out < lower] += 2 * math.pi
    return out


_TWO_PI = 2 * math.pi
_LOWER, _UPPER = JOINT_LOWER.tolist(), JOINT_UPPER.tolist()


def nearest_equivalent_row(q, q_ref) -> list:
    """:func:`nearest_equivalent` of one branch ``q`` (6 floats) near ``q_ref`` (6 floats) within
    the UR5e's joint limits, as a list: the same operations on floats (issue 24)."""
    out = []
    for qi, ri, lo, hi in zip(q, q_ref, _LOWER, _UPPER):
        o = ri + (-((-(qi - ri) + math.pi) % _TWO_PI) + math.pi)
        if o > hi:
            o -= _TWO_PI
        if o < lo:
            o += _TWO_PI
        out.append(o)
    return out


def nearest_branch(rows, q_ref):
    """The branch of ``rows`` (lists of 6 floats) whose 2 pi shift nearest ``q_ref`` (joint by joint,
    within the UR5e's limits: :func:`nearest_equivalent_row`) is nearest to ``q_ref`` (squared
    distance; the first of equal ones), as that shift (a list); None without rows. What
    :func:`lfdia_drake.robot.motion.choose_branch` picks, on floats for a control step."""
    pi, two = math.pi, _TWO_PI
    best, out = math.inf, None
    for q in rows:
        shifted, d = [], 0.0
        for qi, ri, lo, hi in zip(q, q_ref, _LOWER, _UPPER):
            o = ri + (-((-(qi - ri) + pi) % two) + pi)
            if o > hi:
                o -= two
            if o < lo:
                o += two
            shifted.append(o)
            e = o - ri
            d += e * e
            if d >= best:  # the sum only grows: this branch cannot be nearer (the first of equal ones wins)
                break
        else:
            if d < best:  # (a NaN row never is)
                best, out = d, shifted
    return out


def _as_matrix(X) -> np.ndarray:
    if hasattr(X, "GetAsMatrix4"):
        return X.GetAsMatrix4()
    X = np.asarray(X, dtype=float)
    if X.shape != (4, 4):
        raise InputError(f"pose must be a RigidTransform or a (4, 4) array; got shape {X.shape}")
    return X


@dataclasses.dataclass
class IkResult:
    """Outcome of :meth:`RobotKinematics.solve_ik`.

    ``q`` (6,) rad is the solver's answer (also when ``success`` is False);
    ``position_error`` (m) and ``orientation_error`` (rad) are measured
    with the plant's FK; ``solver`` names the solver used.
    """

    q: np.ndarray
    success: bool
    position_error: float
    orientation_error: float
    solver: str


class RobotKinematics:
    """FK and IK of a scenario's arm on a MultibodyPlant context.

    Parameters
    ----------
    plant : MultibodyPlant
        Finalised plant holding the arm (and gripper).
    plant_context : Context
        A context of ``plant``; for clearance constraints it must be part of
        a diagram context connected to a SceneGraph. The context is used
        (and modified) by every call; positions other than the arm's
        (gripper fingers, other bodies) are kept as they are in it.
    robot, gripper : ModelInstanceIndex
        The arm's and gripper's instances (gripper may be None).
    workpiece_offset : (3,) array
        p_FW of the grasped workpiece frame, m, flange frame.
    """

    def __init__(self, plant, plant_context, *, robot, gripper=None, workpiece_offset=(0.0, 0.0, 0.27)):
        from pydrake.math import RigidTransform

        self.plant = plant
        self.context = plant_context
        self.robot = robot
        self.flange = plant.GetFrameByName(FLANGE_FRAME, robot)
        self.base = plant.GetBodyByName("base_link", robot).body_frame()
        idx = [plant.GetJointByName(n, robot).position_start() for n in ARM_JOINTS]
        self.arm_position_indices = np.array(idx)
        self.lower = plant.GetPositionLowerLimits()[self.arm_position_indices]
        self.upper = plant.GetPositionUpperLimits()[self.arm_position_indices]
        self._X_FT = {"flange": RigidTransform(), "workpiece": RigidTransform(np.asarray(workpiece_offset, float))}
        if gripper is not None and plant.HasFrameNamed(TCP_FRAME, gripper):
            tcp = plant.GetFrameByName(TCP_FRAME, gripper)
            self._X_FT["tcp"] = plant.CalcRelativeTransform(plant_context, self.flange, tcp)
        X_WB = plant.CalcRelativeTransform(plant_context, plant.world_frame(), self.base)
        self._X_BW = X_WB.inverse().GetAsMatrix4()
        self._X_TF = {k: v.inverse().GetAsMatrix4() for k, v in self._X_FT.items()}
        # closed-form branches lie in (-pi, pi]; with limits covering that
        # box (the UR5e's +-2 pi, elbow +-pi) no branch needs filtering
        self._limits_hold_all_branches = bool(np.all(self.lower <= -math.pi) and np.all(self.upper >= math.pi))

    # -- frames -------------------------------------------------------------

    def tool_transform(self, frame: str = "flange"):
        """X_FT of tool frame ``frame`` ("flange", "tcp", "workpiece")."""
        try:
            return self._X_FT[frame]
        except KeyError:
            raise InputError(f"unknown tool frame '{frame}' (known: {', '.join(self._X_FT)})") from None

    def set_positions(self, q) -> None:
        """Write arm positions q (6,) rad into the context."""
        q = np.asarray(q, dtype=float)
        if q.shape != (6,):
            raise InputError(f"q must have shape (6,); got {q.shape}")
        full = self.plant.GetPositions(self.context)
        full[self.arm_position_indices] = q
        self.plant.SetPositions(self.context, full)

    # -- forward kinematics ---------------------------------------------------

    def fk(self, q, frame: str = "flange"):
        """Pose X_WT (RigidTransform) of tool frame ``frame`` at q (6,) rad."""
        X_FT = self.tool_transform(frame)
        self.set_positions(q)
        return self.plant.CalcRelativeTransform(self.context, self.plant.world_frame(), self.flange) @ X_FT

    # -- closed-form inverse kinematics --------------------------------------

    def ik(self, X_WT, frame: str = "flange") -> np.ndarray:
        """All closed-form branches reaching X_WT with tool frame ``frame``.

        Returns (k, 6) rad, k in 0..8, angles in (-pi, pi] and inside the
        plant's joint limits; no branch (k = 0) when X_WT is unreachable.
        """
        rows = self.ik_rows(X_WT, frame)
        return np.array(rows) if rows else np.empty((0, 6))

    def ik_rows(self, X_WT, frame: str = "flange") -> list:
        """:meth:`ik` as a list of k lists of 6 floats (a control step's cheaper form)."""
        if frame not in self._X_TF:
            self.tool_transform(frame)  # raises with the known names
        rows = closed_form_ik_rows(self._X_BW @ _as_matrix(X_WT) @ self._X_TF[frame])
        if rows and not self._limits_hold_all_branches:
            lo, hi = (self.lower - 1e-12).tolist(), (self.upper + 1e-12).tolist()
            rows = [r for r in rows if all(a <= v <= b for v, a, b in zip(r, lo, hi))]
        return rows

    # -- Drake IK -------------------------------------------------------------

    def solve_ik(
        self,
        X_WT,
        *,
        frame: str = "flange",
        q_seed,
        q_ref=None,
        min_distance: float | None = None,
        influence_distance: float = 0.05,
        position_tolerance: float = 1e-4,
        orientation_tolerance: float = 1e-3,
        solver: str = "snopt",
        restarts: int = 2,
    ) -> IkResult:
        """Drake ``InverseKinematics`` for one pose, seeded.

        Constraints: position of T within ``position_tolerance`` (m),
        orientation within ``orientation_tolerance`` (rad), joint limits,
        and, if ``min_distance`` (m) is given, every unfiltered geometry
        pair at least that far apart (``MinimumDistanceLowerBoundConstraint``
        with ``influence_distance`` m beyond the bound). Cost: squared
        distance to ``q_ref`` (default ``q_seed``). Non-arm positions stay
        at their context values. ``solver``: "snopt", "ipopt" or "nlopt".

        ``success`` is verified, not the solver's word: FK errors within the
        tolerances, joint limits and the distance bound are re-measured
        (with 1e-6 m or rad slack for the solvers' feasibility tolerance). If
        the first solve fails, up to ``restarts`` more start from the seed
        perturbed by N(0, 0.1 rad) (fixed random stream, so repeatable).
        """
        from pydrake.solvers import IpoptSolver, NloptSolver, SnoptSolver

        solvers = {"snopt": SnoptSolver, "ipopt": IpoptSolver, "nlopt": NloptSolver}
        if solver not in solvers:
            raise InputError(f"solver '{solver}' unknown; expected one of {', '.join(solvers)}")
        impl = solvers[solver]()
        if not impl.available() or not impl.enabled():
            raise KinematicsError(f"solver '{solver}' is not available in this Drake build")
        q_seed = np.asarray(q_seed, dtype=float)
        q_ref = q_seed if q_ref is None else np.asarray(q_ref, dtype=float)
        if q_seed.shape != (6,) or q_ref.shape != (6,):
            raise InputError(f"q_seed and q_ref must have shape (6,); got {q_seed.shape}, {q_ref.shape}")
        prog, qv, X_WT = self._ik_program(X_WT, frame, q_ref, min_distance, influence_distance,
                                          position_tolerance, orientation_tolerance)
        rng = np.random.default_rng(0)
        seed = q_seed
        for attempt in range(restarts + 1):
            full = self.plant.GetPositions(self.context)
            full[self.arm_position_indices] = np.clip(seed, self.lower, self.upper)
            prog.SetInitialGuess(qv, full)
            q = impl.Solve(prog).GetSolution(qv)[self.arm_position_indices]
            result = self._verify(q, X_WT, frame, solver, min_distance, position_tolerance, orientation_tolerance)
            if result.success:
                break
            seed = q_seed + rng.normal(0.0, 0.1, 6)
        return result

    def _ik_program(self, X_WT, frame, q_ref, min_distance, influence_distance, position_tolerance,
                    orientation_tolerance):
        from pydrake.math import RigidTransform
        from pydrake.multibody.inverse_kinematics import InverseKinematics

        X_WT = RigidTransform(_as_matrix(X_WT))
        X_FT = self.tool_transform(frame)
        plant, W = self.plant, self.plant.world_frame()
        ik = InverseKinematics(plant, self.context, with_joint_limits=True)
        p = X_WT.translation()
        box = position_tolerance / math.sqrt(3.0)  # box inside the tolerance ball
        ik.AddPositionConstraint(self.flange, X_FT.translation(), W, p - box, p + box)
        ik.AddOrientationConstraint(W, X_WT.rotation(), self.flange, X_FT.rotation(), orientation_tolerance)
        if min_distance is not None:
            ik.AddMinimumDistanceLowerBoundConstraint(min_distance, influence_distance)
        prog = ik.get_mutable_prog()
        qv = ik.q()
        full = plant.GetPositions(self.context)
        others = np.setdiff1d(np.arange(plant.num_positions()), self.arm_position_indices)
        if len(others):
            prog.AddBoundingBoxConstraint(full[others], full[others], qv[others])
        prog.AddQuadraticErrorCost(np.eye(6), q_ref, qv[self.arm_position_indices])
        return prog, qv, X_WT

    def _verify(self, q, X_WT, frame, solver, min_distance, position_tolerance, orientation_tolerance) -> IkResult:
        if not np.all(np.isfinite(q)):
            return IkResult(q=q, success=False, position_error=math.inf, orientation_error=math.inf, solver=solver)
        X = self.fk(q, frame)
        pos_err = float(np.linalg.norm(X.translation() - X_WT.translation()))
        rot_err = float(X.rotation().InvertAndCompose(X_WT.rotation()).ToAngleAxis().angle())
        slack = _FEASIBILITY_SLACK
        ok = pos_err <= position_tolerance + slack and rot_err <= orientation_tolerance + slack
        ok = ok and bool(np.all(q >= self.lower - slack) and np.all(q <= self.upper + slack))
        if ok and min_distance is not None:
            qo = self.plant.get_geometry_query_input_port().Eval(self.context)
            pairs = qo.ComputeSignedDistancePairwiseClosestPoints(min_distance)
            ok = all(d.distance >= min_distance - slack for d in pairs)
        return IkResult(q=q, success=ok, position_error=pos_err, orientation_error=rot_err, solver=solver)
