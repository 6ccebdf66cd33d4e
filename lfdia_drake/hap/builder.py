"""Build the HAP eps-GHA map of a scenario (thesis Section 3.3, Fig. 3.3).

1. Per-pose stage (:mod:`.ik_stage`): all IK branches, joint limits, static
   collisions and the branches' clearance to the scene (a branch closer than
   ``clearance_margin_m`` counts as colliding); run through the executor in
   chunks.
2. The pose graph and its nearest-branch tables (:mod:`.graph`).
3. Subspaces: up to ``n_subspaces`` rounds; each round draws ``n_roots``
   (pose, branch) roots among the poses no earlier subspace maps (after the
   first round only roots within ``zeta`` of the first subspace's mean
   configuration), grows a map from each (:mod:`.propagation`, through the
   executor; eps bounds the pairs ``eps_scope`` names), with a ``c_max`` penalty for entering poses already mapped,
   and keeps the one with the lowest objective.
4. R* is the subspace that maps the most poses (Problem 1: maximal coverage).

Dynamic objects of the scenario are not part of the static build: they are
applied afterwards as run-time updates (Section 3.3, last paragraph), so a
map of a scenario with an object equals the static map plus that update.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from lfdia_drake.common.errors import InputError, ScenarioError
from lfdia_drake.hap.drake_ik import DRAKE_IK_CHUNK
from lfdia_drake.hap.executor import SerialExecutor
from lfdia_drake.hap.ik_stage import joint_difference
from lfdia_drake.hap.parameters import HapParameters
from lfdia_drake.hap.task_space import HapTaskSpace, task_space_of
from lfdia_drake.hap.worker import (IK_METHODS, ProblemData, collision_model, gc_paused, ik_task, root_task,
                                    static_scenario_yaml)

#: Poses per IK task.
IK_CHUNK = 500


def parameters_of(scenario) -> HapParameters:
    """The scenario's ``hap`` parameters (defaults where it has none)."""
    cfg = getattr(scenario, "hap", None)
    if cfg is None:
        return HapParameters()
    return HapParameters.from_dict(dataclasses.asdict(cfg), where=f"scenario '{scenario.name}': hap")


def build_hap_map(scenario, *, parameters: HapParameters | None = None, executor=None, progress=None,
                  task_space: HapTaskSpace | None = None, gripper_opening: float | None = None,
                  ik: str = "closed_form"):
    """The eps-GHA map of ``scenario``'s task space for its robot and static scene.

    Parameters
    ----------
    scenario : Scenario
    parameters : HapParameters, optional (default: the scenario's ``hap`` or the defaults)
    executor : optional, see :mod:`.executor` (default: this process)
    progress : callable ``progress(stage: str, done: int, total: int)``, optional
    task_space : HapTaskSpace, optional; default the scenario's ``task_space``
    gripper_opening : m, optional; default the scenario's initial opening
    ik : "closed_form" (default; the UR5e's all-branch closed form) or "drake"
        (Drake InverseKinematics seeded from neighbouring poses, for robots
        without a closed form; :mod:`.drake_ik`, much slower)

    Returns
    -------
    HapMap
    """
    if ik not in IK_METHODS:
        raise InputError(f"build_hap_map: ik = {ik!r}; expected one of {', '.join(IK_METHODS)}")
    with gc_paused():  # here; pool workers pause it per root task (forked ones inherit it paused)
        return _build(scenario, parameters, executor, progress, task_space, gripper_opening, ik)


def _build(scenario, parameters, executor, progress, task_space, gripper_opening, ik):
    from lfdia_drake.hap.map import HapMap

    t0 = time.perf_counter()
    params = parameters_of(scenario) if parameters is None else parameters
    ts = task_space_of(scenario) if task_space is None else task_space
    opening = scenario.initial_gripper_opening if gripper_opening is None else float(gripper_opening)
    executor = SerialExecutor() if executor is None else executor
    yaml_text = static_scenario_yaml(scenario)
    report = progress or (lambda stage, done, total: None)

    model = collision_model(yaml_text, opening)  # built here first: forked workers inherit it
    X = ts.transforms()
    if ik == "drake":  # a sequential, neighbour-seeded sweep per chunk: chunks fixed for identical maps
        size = DRAKE_IK_CHUNK
    else:
        size = max(100, min(IK_CHUNK, -(-len(X) // (4 * getattr(executor, "workers", 1)))))
    chunks = [(X[s:s + size], ts.frame) for s in range(0, len(X), size)]
    parts = executor.map(_ik_shared, (yaml_text, opening, ik, params.clearance_margin_m), chunks,
                         progress=lambda d, n: report("ik", d, n))
    branches, n_ik, free, clearance = (np.concatenate([p[j] for p in parts]) for j in range(4))

    data = ProblemData(scenario_yaml=yaml_text, gripper_opening=opening, positions=ts.positions,
                       branches=branches, free=free, parameters=params.as_dict(),
                       orientation=ts.orientation_labels())
    digest = data.digest()
    subspaces = _grow_subspaces(data, digest, params, executor, report)
    from lfdia_drake.hap.hashing import model_fingerprints

    return HapMap(fingerprints=model_fingerprints(model, ts), scenario=scenario, task_space=ts, parameters=params,
                  branches=branches, n_ik=n_ik, free=free, branch_clearance=clearance, subspaces=subspaces,
                  lower=model.kinematics.lower, upper=model.kinematics.upper,
                  build_time_s=time.perf_counter() - t0, gripper_opening=opening, apply_dynamic_objects=True)


def _ik_shared(shared, X_WT, frame):
    yaml_text, opening, ik, margin = shared
    return ik_task(yaml_text, opening, X_WT, frame, ik, margin)


def _grow_subspaces(data: ProblemData, digest: str, params: HapParameters, executor, report) -> list:
    from lfdia_drake.hap.ik_stage import wrapping_joints

    rng = np.random.default_rng(params.seed)
    n = len(data.branches)
    covered = np.zeros(n, dtype=bool)
    subspaces = []
    mean0 = None
    model = collision_model(data.scenario_yaml, data.gripper_opening)
    wraps = wrapping_joints(model.kinematics.lower, model.kinematics.upper)
    for k in range(params.n_subspaces):
        eligible = data.free & ~covered[:, None]
        if mean0 is not None:
            d = joint_difference(data.branches, mean0, wraps)
            eligible &= np.sqrt(np.sum(d * d, axis=-1)) <= params.zeta  # NaN -> False
        pairs = np.argwhere(eligible)
        if len(pairs) == 0:
            break
        roots = pairs[rng.choice(len(pairs), size=min(params.n_roots, len(pairs)), replace=False)]
        penalty = np.where(covered, params.c_max, 0.0)
        tasks = [(digest, int(r), int(b), penalty) for r, b in roots]
        runs = executor.map(root_task, data, tasks, progress=lambda d_, n_: report(f"subspace {k + 1}", d_, n_))
        best = min(runs, key=lambda s: (s.objective, s.root))
        subspaces.append(best)
        covered |= best.mapped
        if mean0 is None:
            mean0 = np.mean(best.configuration[best.mapped], axis=0)
    if not subspaces:
        raise ScenarioError("no pose of the task space has a collision-free IK solution; nothing to map")
    return subspaces

