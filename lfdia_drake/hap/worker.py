"""Tasks of a HAP build that an executor runs (in this process, a process pool or Dask workers).

Each task is a module-level function of picklable arguments. A worker keeps
the last problem it saw (collision model, pose graph, segment cache) keyed
by a digest, so the tasks of one build share them and a worker builds them
once. Results do not depend on where a task ran.
"""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import hashlib
import math

import numpy as np

from lfdia_drake.hap.graph import build_pose_graph
from lfdia_drake.hap.ik_stage import branch_clearance, solve_poses, wrapping_joints
from lfdia_drake.hap.parameters import MAX_CLEARANCE_MARGIN_M, HapParameters
from lfdia_drake.hap.propagation import SegmentChecker, propagate

#: Relative slack of the pruning bound: a run is abandoned only when its objective's lower bound exceeds
#: the best by more than rounding (sums in another order) could explain.
BOUND_SLACK = 1e-9

_MODELS: dict = {}
_PROBLEMS: dict = {}


@dataclasses.dataclass
class ProblemData:
    """What every root task needs: scenario (Drake YAML text), gripper opening (m),
    poses' positions (N, 3) m, IK branches (N, 8, 6) rad, free (N, 8) (contact-free
    and at least the clearance margin from the scene), parameters and the poses'
    orientation labels (N,) int (equal labels: same orientation)."""

    scenario_yaml: str
    gripper_opening: float
    positions: np.ndarray
    branches: np.ndarray
    free: np.ndarray
    parameters: dict
    orientation: np.ndarray

    def digest(self) -> str:
        h = hashlib.sha256(self.scenario_yaml.encode())
        h.update(repr((self.gripper_opening, sorted(self.parameters.items()))).encode())
        for a in (self.positions, self.branches, self.free, self.orientation):
            h.update(np.ascontiguousarray(a).tobytes())
        return h.hexdigest()


def static_scenario_yaml(scenario) -> str:
    """The scenario without its dynamic objects, as Drake YAML text (what workers rebuild)."""
    from pydrake.common.yaml import yaml_dump_typed

    return yaml_dump_typed(dataclasses.replace(scenario, dynamic_objects=[]))


def collision_model(scenario_yaml: str, gripper_opening: float):
    """A cached static CollisionModel of the scenario (no dynamic objects)."""
    key = (hashlib.sha256(scenario_yaml.encode()).hexdigest(), float(gripper_opening))
    if key not in _MODELS:
        from lfdia_drake.robot.collision import CollisionModel
        from lfdia_drake.robot.scenario import load_scenario

        _MODELS.clear()
        _MODELS[key] = CollisionModel(load_scenario(text=scenario_yaml), gripper_opening=gripper_opening)
    return _MODELS[key]


@contextlib.contextmanager
def gc_paused():
    """Python's cyclic garbage collector paused for a build step (restored after, if it was on).

    A build allocates millions of short-lived lists and tuples (the graph's rows, heap entries);
    their count triggers collections, and a full one traverses every object of the process, pydrake's
    included: about 0.3 s of a 2 s ``chapter3_wall`` build. Nothing a build makes is cyclic garbage
    (reference counting frees it); anything that is, is collected once the collector runs again.
    """
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


IK_METHODS = ("closed_form", "drake")

#: Clearances below this are stored exactly (m); beyond it as inf (the query's horizon).
CLEARANCE_HORIZON_M = MAX_CLEARANCE_MARGIN_M


def ik_task(scenario_yaml: str, gripper_opening: float, X_WT: np.ndarray, frame: str, ik: str = "closed_form",
            margin: float = 0.0):
    """IK branches, static collision and clearance of a chunk of poses.

    Returns ``(branches (n, 8, 6) rad, n_ik (n,), free (n, 8), clearance (n, 8) m)``:
    :func:`.ik_stage.solve_poses`, then :func:`.ik_stage.branch_clearance` of
    the contact-free branches; ``free`` = contact-free and clearance >= ``margin`` m.
    ``ik``: "closed_form" (the UR5e's all-branch closed form) or "drake"
    (:class:`.drake_ik.NeighbourSeededIk`, fresh for each chunk so the result
    does not depend on which worker solved which chunk before).
    """
    model = collision_model(scenario_yaml, gripper_opening)
    ik_function = None
    if ik == "drake":
        from lfdia_drake.hap.drake_ik import NeighbourSeededIk

        ik_function = NeighbourSeededIk(model.kinematics, q_home=model.scenario.initial_position)
    branches, n_ik, contact_free = solve_poses(model, X_WT, frame, ik_function=ik_function)
    clearance = branch_clearance(model, branches, contact_free, horizon=CLEARANCE_HORIZON_M)
    return branches, n_ik, contact_free & (clearance >= margin), clearance


class Problem:
    """Pose graph, joint limits and segment cache of one build."""

    def __init__(self, data: ProblemData, model=None):
        self.data = data
        self.parameters = HapParameters.from_dict(data.parameters)
        self.model = model if model is not None else collision_model(data.scenario_yaml, data.gripper_opening)
        self.lower = self.model.kinematics.lower
        self.upper = self.model.kinematics.upper
        self.wraps = wrapping_joints(self.lower, self.upper)
        p = self.parameters
        self.graph = build_pose_graph(data.positions, data.branches, data.free, radius=p.ball_radius_m,
                                      eps=p.eps_rad, wraps=self.wraps, orientation=data.orientation)
        self.segments = SegmentChecker(self.model, p.interpolation_step_rad)
        self.best: dict = {}  # penalty digest -> lowest objective of a complete run with that penalty

    def run_root(self, root: int, branch: int, penalty: np.ndarray):
        """One propagation; abandoned (``pruned``) once it cannot beat the best complete run this worker
        made with the same penalty (same subspace round), which the round keeps instead."""
        p = self.parameters
        key = hashlib.sha256(np.ascontiguousarray(penalty).tobytes()).hexdigest()
        best = self.best.get(key, math.inf)
        s = propagate(self.graph, self.data.branches, self.data.free, root=root, root_branch=branch,
                      eps=p.eps_rad, wraps=self.wraps, lower=self.lower, upper=self.upper, penalty=penalty,
                      c_max=p.c_max, segments=self.segments,
                      bound_same_orientation=p.eps_scope == "same_orientation",
                      bound=best + BOUND_SLACK * max(1.0, abs(best)) if math.isfinite(best) else math.inf)
        if not s.pruned:
            self.best[key] = min(best, s.objective)
        return s


def problem_for(data: ProblemData, digest: str) -> Problem:
    if digest not in _PROBLEMS:
        _PROBLEMS.clear()
        _PROBLEMS[digest] = Problem(data)
    return _PROBLEMS[digest]


def root_task(data: ProblemData, digest: str, root: int, branch: int, penalty: np.ndarray):
    """One map generation from a root (see :func:`.propagation.propagate`)."""
    with gc_paused():
        return problem_for(data, digest).run_root(root, branch, penalty)
