"""Synthetic, human-like pick-and-place demonstrations with ground truth.

:func:`generate_pick_and_place` imitates the thesis' demonstration (Sections
4.4 and 6.2, Fig. 4.7/4.8): a worker moves a tracked mock-up gripper (body
``device``, its TCP frame) to pick an 8 cm dice (``workpiece``) from the
workbench and set it into a 9 x 9 x 1 cm recess of a jig
(``assembly_point``), tracked at 100 Hz in the robot base frame of a UR5e
standing on the table (table top at ``table_z``).

The device follows rest-to-rest minimum-jerk segments through the MTM-1
elements reach, grasp, move, position, release and a final reach (retreat),
with short pauses between elements; it keeps the tool pointing down with
yaw changes and small mid-motion tilts. The workpiece is rigidly attached to
the device (with the grasp offset) between the grasp and release instants
and rests otherwise; it ends in the recess. A short tremor ("jerky motion",
Fig. 4.8) disturbs the move. Gaussian tracking noise is added to every body.

Ground-truth conventions (:class:`GroundTruth`):

* element intervals are contiguous, from the first motion's start to the
  last motion's end; consecutive elements meet at the middle of the pause
  separating them (the initial and final rests of ``rest`` s are outside);
* the pause between grasp and move, and between position and release, also
  holds the gripper actuation dwell; the gripper closes 35 % into the first
  (before the grasp/move boundary) and opens 65 % into the second (after the
  position/release boundary); ``gripper`` is 1 from the grasp instant to the
  release instant;
* a failed first approach (``failed_approach=True``) belongs to the reach.

All randomness comes from ``seed`` through separate streams for the scene,
the timing, the disturbance and the noise, so e.g. changing the noise level
keeps the placements and timing of a seed.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

import numpy as np

from lfdia_drake.common import rotations
from lfdia_drake.demonstration.container import BodyTrajectory, Demonstration
from lfdia_drake.common.errors import InputError
from lfdia_drake.common.values import MAX_DURATION_S, MAX_POSITION_M, MAX_RATE_HZ, MAX_SPEED_FACTOR, MAX_YAW_DEG
from lfdia_drake.demonstration.synthetic.plan import Timeline, sample_scene
from lfdia_drake.demonstration.synthetic.script import plan_device

ELEMENTS = ("reach", "grasp", "move", "position", "release", "reach")


@dataclass(frozen=True)
class SyntheticParams:
    """Parameters of :func:`generate_pick_and_place` (SI units, angles in deg).

    Attributes
    ----------
    seed : int
    rate : float
        Sample rate, Hz.
    speed : float
        Speed factor; motion and gripper-dwell durations are divided by it.
    pause_range : (float, float)
        Pause lengths between elements are uniform in this range, s.
    stop_pauses : bool
        Use clear stops of 0.5 to 1.0 s between elements instead.
    noise_position : float
        Tracking noise std per axis, m.
    noise_orientation : float
        Tracking noise std of the rotation-vector components, rad.
    workpiece_pose, assembly_pose : (x, y, yaw_deg) or None
        Given placements; None draws them within ``bounds_x``/``bounds_y``.
    start_position : (x, y, z) or None
        Device start position, m (None: near (0.30, 0, table_z + 0.30)).
    table_z : float
        Height of the table top in the robot base frame, m.
    bounds_x, bounds_y : (float, float)
        Placement bounds of the object centres, m.
    min_separation : float
        Smallest distance between workpiece and jig centres, m.
    jerk_amplitude, jerk_duration : float
        Peak displacement (m) and length (s) of the tremor during the move;
        amplitude 0 disables it.
    failed_approach : bool
        Approach the workpiece, back off without grasping, then come back.
    gripper_signal : bool
        False records no gripper column (``gripper=None``).
    grasp : bool
        False: the device wanders over the bench, the workpiece never moves.
    rest : float
        Stationary time at start and end, s.
    """

    seed: int = 0
    rate: float = 100.0
    speed: float = 1.0
    pause_range: tuple = (0.15, 0.35)
    stop_pauses: bool = False
    noise_position: float = 0.0005
    noise_orientation: float = 0.002
    workpiece_pose: tuple | None = None
    assembly_pose: tuple | None = None
    start_position: tuple | None = None
    table_z: float = 0.0
    bounds_x: tuple = (0.35, 0.60)
    bounds_y: tuple = (-0.35, 0.35)
    min_separation: float = 0.20
    jerk_amplitude: float = 0.004
    jerk_duration: float = 0.2
    failed_approach: bool = False
    gripper_signal: bool = True
    grasp: bool = True
    rest: float = 1.0

    def __post_init__(self):
        positive = {"rate": self.rate, "speed": self.speed, "jerk_duration": self.jerk_duration}
        for name, value in positive.items():
            if not (np.isfinite(value) and value > 0):
                raise InputError(f"{name} must be > 0; got {value}")
        nonneg = {"noise_position": self.noise_position, "noise_orientation": self.noise_orientation,
                  "jerk_amplitude": self.jerk_amplitude, "rest": self.rest}
        for name, value in nonneg.items():
            if not (np.isfinite(value) and value >= 0):
                raise InputError(f"{name} must be >= 0; got {value}")
        # upper bounds, so a typo is refused before the samples are allocated (1e7 Hz asks for GiB)
        for name, value, high, limit in (("rate", self.rate, MAX_RATE_HZ, "MAX_RATE_HZ"),
                                         ("speed", self.speed, MAX_SPEED_FACTOR, "MAX_SPEED_FACTOR"),
                                         ("speed", 1.0 / self.speed, MAX_SPEED_FACTOR, "1 / MAX_SPEED_FACTOR"),
                                         ("rest", self.rest, MAX_DURATION_S, "MAX_DURATION_S"),
                                         ("jerk_duration", self.jerk_duration, MAX_DURATION_S, "MAX_DURATION_S")):
            if value > high:
                raise InputError(f"{name} = {getattr(self, name):g} is beyond its bound ({limit} = {high:g})")
        lo, hi = self.pause_range
        if not (0 <= lo <= hi <= MAX_DURATION_S):
            raise InputError(f"pause_range must satisfy 0 <= min <= max <= {MAX_DURATION_S:g} s (MAX_DURATION_S); "
                             f"got {self.pause_range}")
        for name in ("workpiece_pose", "assembly_pose", "start_position"):
            value = getattr(self, name)
            # (x, y, yaw_deg) placements or the start (x, y, z): each within MAX_POSITION_M, yaw two turns
            high = np.array([MAX_POSITION_M, MAX_POSITION_M, MAX_YAW_DEG if name.endswith("_pose") else MAX_POSITION_M])
            if value is not None and (len(value) != 3 or not np.all(np.isfinite(value))
                                      or np.any(np.abs(value) > high)):
                raise InputError(f"{name} must be three finite numbers within +-{high.tolist()} "
                                 f"(MAX_POSITION_M, MAX_YAW_DEG); got {value}")

    @property
    def pauses(self) -> tuple:
        """The pause range in effect, s."""
        return (0.5, 1.0) if self.stop_pauses else tuple(self.pause_range)


@dataclass(frozen=True, eq=False)
class GroundTruth:
    """What really happened in a synthetic demonstration.

    Attributes
    ----------
    intervals : list of (str, float, float)
        MTM-1 elements ``(name, t_start, t_end)`` in s, contiguous; empty
        when nothing was grasped.
    grasp_time, release_time : float or None
        Gripper close and open instants, s.
    workpiece_start, assembly_point, workpiece_final : (ndarray (3,), ndarray (4,))
        True object poses (p in m, q as (w, x, y, z)).
    pauses : list of (float, float)
        Stationary spans of the device between motions, s.
    events : dict of str to (float, float)
        Other spans, e.g. ``"jerk"``, ``"failed_approach"``.
    motion_start, motion_end : float
        Start of the first and end of the last device motion, s.
    params : SyntheticParams
    clean : Demonstration
        The same demonstration without tracking noise.
    """

    intervals: list
    grasp_time: float | None
    release_time: float | None
    workpiece_start: tuple
    assembly_point: tuple
    workpiece_final: tuple
    pauses: list
    events: dict
    motion_start: float
    motion_end: float
    params: SyntheticParams
    clean: Demonstration = field(repr=False)

    def to_dict(self) -> dict:
        """JSON-ready dict (without ``clean``)."""
        pose = lambda pq: {"p": list(map(float, pq[0])), "q": list(map(float, pq[1]))}  # noqa: E731
        return {
            "intervals": [[n, float(a), float(b)] for n, a, b in self.intervals],
            "grasp_time": self.grasp_time, "release_time": self.release_time,
            "workpiece_start": pose(self.workpiece_start), "assembly_point": pose(self.assembly_point),
            "workpiece_final": pose(self.workpiece_final),
            "pauses": [[float(a), float(b)] for a, b in self.pauses],
            "events": {k: [float(a), float(b)] for k, (a, b) in self.events.items()},
            "motion_start": self.motion_start, "motion_end": self.motion_end,
            "params": asdict(self.params),
        }


def _tremor(t, rng, span, amplitude):
    """Displacements (n, 3), m: 1.5 cycles in a Hann window over ``span``, peak ``amplitude`` mid-span."""
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    u = np.clip((t - span[0]) / (span[1] - span[0]), 0.0, 1.0)
    shape = np.sin(3.0 * np.pi * u) * np.sin(np.pi * u) ** 2
    return amplitude * shape[:, None] * direction


def _workpiece_track(t, dev_p, dev_q, scene, grasp_time, release_time):
    """True workpiece poses: at rest, rigidly carried, then seated on the jig."""
    n = len(t)
    p = np.tile(scene.workpiece[0], (n, 1))
    q = np.tile(scene.workpiece[1], (n, 1))
    if grasp_time is None:
        return p, q
    held = (t >= grasp_time) & (t < release_time)
    if held.any():
        R = rotations.to_rotation_matrix(dev_q[held])
        p[held] = dev_p[held] + R @ scene.tcp_to_workpiece[0]
        q[held] = rotations.multiply(dev_q[held], scene.tcp_to_workpiece[1])
    after = t >= release_time
    p[after], q[after] = scene.workpiece_final
    return p, q


def _noisy(rng, p, q, params):
    p = p + rng.normal(scale=params.noise_position, size=p.shape)
    r = rng.normal(scale=params.noise_orientation, size=p.shape)
    q = rotations.multiply(rotations.rotation_vector_to_quaternion(r), q)
    return p, rotations.normalize(q)


def generate_pick_and_place(params: SyntheticParams | None = None, **overrides):
    """Generate one synthetic pick-and-place demonstration.

    Parameters
    ----------
    params : SyntheticParams, optional
        Base parameters (default ``SyntheticParams()``).
    **overrides
        Fields of :class:`SyntheticParams` to change, e.g. ``seed=3``.

    Returns
    -------
    demo : Demonstration
        Bodies ``device``, ``workpiece``, ``assembly_point``; ``gripper``
        unless ``gripper_signal=False``.
    truth : GroundTruth
    """
    params = replace(params or SyntheticParams(), **overrides)
    seq = np.random.SeedSequence(params.seed)
    rng_scene, rng_time, rng_jerk, rng_noise = (np.random.default_rng(s) for s in seq.spawn(4))
    scene = sample_scene(rng_scene, params)
    timeline = Timeline(params.rest, scene.start)
    plan = plan_device(timeline, scene, rng_time, params)
    total = timeline.t + params.rest
    t = np.arange(int(round(total * params.rate)) + 1) / params.rate
    dev_p, dev_q = timeline.evaluate(t, scene.start)
    events = dict(plan["events"])
    if params.grasp and params.jerk_amplitude > 0:
        m0, m1 = plan["move_span"]
        tj = m0 + rng_jerk.uniform(0.45, 0.65) * (m1 - m0)
        events["jerk"] = (tj, tj + params.jerk_duration)
        dev_p = dev_p + _tremor(t, rng_jerk, events["jerk"], params.jerk_amplitude)
    wp_p, wp_q = _workpiece_track(t, dev_p, dev_q, scene, plan["grasp_time"], plan["release_time"])
    ap_p = np.tile(scene.assembly_point[0], (len(t), 1))
    ap_q = np.tile(scene.assembly_point[1], (len(t), 1))
    gripper = None
    if params.gripper_signal:
        gripper = np.zeros(len(t))
        if plan["grasp_time"] is not None:
            gripper[(t >= plan["grasp_time"]) & (t < plan["release_time"])] = 1.0
    true = {"device": (dev_p, dev_q), "workpiece": (wp_p, wp_q), "assembly_point": (ap_p, ap_q)}
    source = f"synthetic pick-and-place (seed {params.seed})"
    clean = Demonstration(t, {k: BodyTrajectory(*v, name=k) for k, v in true.items()}, gripper, source)
    noisy = {k: BodyTrajectory(*_noisy(rng_noise, *v, params), name=k) for k, v in true.items()}
    demo = Demonstration(t, noisy, gripper, source)
    truth = GroundTruth(
        intervals=plan["intervals"], grasp_time=plan["grasp_time"], release_time=plan["release_time"],
        workpiece_start=scene.workpiece, assembly_point=scene.assembly_point,
        workpiece_final=scene.workpiece_final if params.grasp else scene.workpiece,
        pauses=plan["pauses"], events=events, motion_start=plan["motion_start"],
        motion_end=plan["motion_end"], params=params, clean=clean)
    return demo, truth
