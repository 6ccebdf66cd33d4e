"""The closed-loop reproduction Diagram (issue 10) against the NumPy reproduction.

The NumPy reproduction (:func:`lfdia_drake.mtm.reproduction.reproduce`, RK4 at
dt = 0.01 s) is the reference: the Diagram's controller (sequencer + CDMP
+ coupling at a 0.01 s control period) must follow it exactly without
coupling (the same RK4 map) and within a stated tolerance with coupling
(held coupling over a step instead of one evaluation per RK4 stage).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from lfdia_drake.common import rotations as rot
from lfdia_drake.robot.collision import CollisionModel
from lfdia_drake.data import example_path
from lfdia_drake.demonstration import read_demonstration
from lfdia_drake.diagrams.closed_loop_plan import plan_task
from lfdia_drake.diagrams.skill_controller import build_skill_controller, simulate_skill_controller
from lfdia_drake.common.errors import LfdiaWarning
from lfdia_drake.apps.example_job import AVOIDING_ROLES, block_field, relocation_of
from lfdia_drake.fields.potential_fields import PotentialField
from lfdia_drake.robot.scenario import load_builtin_scenario
from lfdia_drake.fields.scene import build_field
from lfdia_drake.mtm.learning import learn_task
from lfdia_drake.mtm.reproduction import reproduce

DT = 0.01
#: Coupled skills: Diagram (coupling held over a 10 ms step) vs NumPy (RK4 stages), m.
COUPLED_TOLERANCE_M = 6e-3


@pytest.fixture(scope="module")
def example():
    task = learn_task(read_demonstration(example_path("pick_and_place.csv")), segmentation="auto")
    scenario = load_builtin_scenario("pick_place_example")
    kin = CollisionModel(scenario).kinematics
    return task, relocation_of(task), scenario, kin


def _field(scenario, kin, lam):
    """The example's block field with repulsion ``lam`` in x, y, z (TCP frame shape)."""
    base = block_field(scenario, kin)
    gains = build_field(scenario, {"block": {"lam": [lam] * 3 + [0.0] * 3}}, end_effector="ee_carrying")
    return PotentialField(base.end_effector, gains.shapes)


def _max_difference(ref, run):
    """Largest position difference (m) per skill at common instants."""
    out = []
    ref_steps = np.round(ref.t / DT).astype(int)
    for k in range(len(ref.skills)):
        m = run.skill == k
        idx = np.searchsorted(ref_steps, np.round(run.t[m] / DT).astype(int))
        ok = idx < len(ref.t)
        out.append(float(np.abs(run.pose[m][ok, :3] - ref.positions[idx[ok]]).max()))
    return np.array(out)


def _cdmp_references(dmp, tau, start, goal, n):
    """Positions (n + 1, 3) m of one uncoupled skill every DT from ``start`` to ``goal`` ((p, q)
    each): a classical RK4 stepped stage by stage on the CDMP ODE (eqs. 3.5 to 3.7 in error
    coordinates, phase in closed form), and SciPy's DOP853 on the same ODE. Written here, apart
    from the step maps that the NumPy rollout and the Diagram share."""
    from scipy.integrate import solve_ivp

    K, D = dmp.stiffness, dmp.damping
    y0 = np.concatenate([start[0] - goal[0], rot.orientation_error(goal[1], start[1])])

    def f(t, x):
        s = np.exp(-dmp.alpha_s * t / tau)
        return np.concatenate([x[6:], K * (y0 * s + dmp.forcing([s])[0] - x[:6]) - D * x[6:]]) / tau

    x = np.concatenate([y0, np.zeros(6)])
    rk4 = [x]
    for j in range(n):
        t = j * DT
        k1 = f(t, x)
        k2 = f(t + DT / 2, x + DT / 2 * k1)
        k3 = f(t + DT / 2, x + DT / 2 * k2)
        k4 = f(t + DT, x + DT * k3)
        x = x + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        rk4.append(x)
    ivp = solve_ivp(f, (0.0, n * DT), rk4[0], method="DOP853", rtol=1e-11, atol=1e-12, t_eval=DT * np.arange(n + 1))
    return np.array(rk4)[:, :3] + goal[0], ivp.y[:3].T + goal[0]


def test_uncoupled_task_equals_numpy_also_with_changed_tau(example):
    task, rel, _, _ = example
    for scale in (1.0, 0.5):
        taus = scale * np.array([s.dmp.tau for s in task.skills])
        ref = reproduce(task, taus=taus, relocation=rel, dt=DT)
        plan = plan_task(task, taus=taus, relocation=rel)
        run = simulate_skill_controller(plan, period=DT)
        assert np.all(_max_difference(ref, run) < 1e-9)
        for k, step in enumerate(plan.steps):  # each skill from where the last one ended
            m = np.flatnonzero(run.skill == k)
            start = plan.start_pose if k == 0 else (run.pose[m[0] - 1, :3], run.pose[m[0] - 1, 3:])
            rk4, ivp = _cdmp_references(plan.dmps[k], taus[k], start, step.goal, len(m))
            assert np.abs(run.pose[m, :3] - rk4[1:]).max() < 1e-9  # the same scheme: to rounding
            assert np.abs(run.pose[m, :3] - ivp[1:]).max() < 1e-6  # RK4's error at 10 ms: about 1e-8 m
        np.testing.assert_allclose([s["t_end_s"] for s in run.skills], [s.t_end_s for s in ref.skills], atol=1e-9)
        assert all(s["reason"] == "settled" for s in run.skills)


def test_coupled_task_agrees_with_numpy_also_with_changed_tau(example):
    task, rel, scenario, kin = example
    field = block_field(scenario, kin)
    avoid = [i for i, s in enumerate(task.skills) if s.role in AVOIDING_ROLES]
    couplings = {i: field.coupling() for i in avoid}
    base = np.array([s.tau_s for s in reproduce(task, mode="collaborative", relocation=rel, dt=DT,
                                                couplings=couplings).skills])
    for scale in (1.0, 1.5):
        taus = scale * base
        ref = reproduce(task, taus=taus, relocation=rel, dt=DT, couplings=couplings)
        plan = plan_task(task, taus=taus, relocation=rel, field=field, skill_scenes={i: 0 for i in avoid})
        run = simulate_skill_controller(plan, period=DT)
        diff = _max_difference(ref, run)
        assert diff.max() < COUPLED_TOLERANCE_M, diff
        assert diff[0] < 1e-9 and diff[1] < 1e-9  # uncoupled reach and grasp: exact
        np.testing.assert_allclose([s["t_end_s"] for s in run.skills], [s.t_end_s for s in ref.skills], atol=1e-9)


def test_continuous_coupled_diagram_has_one_tau(example):
    """configure_cdmp used to leave the coupling's own tau at tau_dem (28 mm off at tau_dem / 2)."""
    from lfdia_drake.diagrams.reproduction_coupled import simulate_coupled_cdmp

    task, rel, scenario, kin = example
    field = _field(scenario, kin, 1.0)
    dmp = task.skills[2].dmp
    tau = 0.5 * dmp.tau
    sim = simulate_coupled_cdmp(dmp, field, dt=0.05, tau=tau, period=None, accuracy=1e-7)
    ref = dmp.rollout(dt=0.001, tau=tau, coupling=field.coupling())
    assert np.abs(ref.coupling_acceleration).max() > 1.0  # the field acts
    n = min(len(sim.t), len(ref.t[::50]))
    np.testing.assert_allclose(sim.positions[:n], ref.positions[::50][:n], atol=5e-4)


def test_braked_skill_runs_on_until_settled_or_reports(example):
    task, rel, scenario, kin = example
    results = {}
    for lam in (3.0, 6.0):  # with the learner's 22 RBFs for the move (2 and 4 with Table B.5's 9)
        field = _field(scenario, kin, lam)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            ref = reproduce(task, mode="industrial", relocation=rel, dt=DT, couplings={2: field.coupling()})
        assert any(issubclass(w.category, LfdiaWarning) and "'move' ends" in str(w.message) for w in caught)
        plan = plan_task(task, taus=[s.tau_s for s in ref.skills], relocation=rel, field=field, skill_scenes={2: 0})
        results[lam] = (ref, simulate_skill_controller(plan, period=DT))
    ref, run = results[3.0]  # NumPy stops 8 mm short at tau; the Diagram runs on and settles
    assert np.linalg.norm(ref.skills[2].rollout.positions[-1] - ref.skills[2].goal[0]) > 5e-3
    move = run.skills[2]
    assert move["reason"] == "settled" and move["end_distance_m"] <= 5e-3
    assert move["t_end_s"] - move["t_start_s"] > ref.skills[2].tau_s
    _, run = results[6.0]  # held in front of the block: a reported timeout, with the distance
    move = run.skills[2]
    assert move["reason"] == "timeout" and move["end_distance_m"] > 0.1
    assert run.skills[3]["t_start_s"] == pytest.approx(move["t_end_s"])
    # the live arm's setting: that skill's timeout halts the sequence, no next skill starts
    import dataclasses

    plan = plan_task(task, taus=[s.tau_s for s in results[6.0][0].skills], relocation=rel,
                     field=_field(scenario, kin, 6.0), skill_scenes={2: 0})
    plan = dataclasses.replace(plan, settings=dataclasses.replace(plan.settings, halt_on_timeout=(2,)))
    halted = simulate_skill_controller(plan, period=DT)
    assert halted.skills[2]["reason"] == "timeout" and halted.skills[2]["end_distance_m"] > 0.1
    assert halted.skills[3]["t_start_s"] is None and halted.skills[3]["reason"] == "pending"


def test_goal_moving_mid_skill_keeps_the_pose_continuous_and_converges(example):
    task, rel, _, _ = example
    taus = [s.dmp.tau for s in task.skills]
    plan = plan_task(task, taus=taus, relocation=rel)
    X_WW = rel.workpiece
    shift = np.array([0.03, -0.02, 0.0])
    t_move = 2.0  # inside the first reach (goal frame: the workpiece)

    def tracked(t):
        return {"workpiece": (X_WW[0] + (shift if t >= t_move else 0.0), X_WW[1])}

    plan.steps[:] = plan.steps[:2]  # reach and grasp are enough
    plan.dmps[:] = plan.dmps[:2]
    run = simulate_skill_controller(plan, period=DT, tracked=tracked)
    steps = np.linalg.norm(np.diff(run.pose[:, :3], axis=0), axis=1)
    assert steps.max() < 0.005  # < 0.5 m/s at 10 ms: no jump when the goal moved
    moved = (X_WW[0] + shift, X_WW[1])
    for k in (0, 1):
        p_goal = moved[0] + rot.to_rotation_matrix(moved[1]) @ task.skills[k].X_FGoal[0]
        end = run.pose[run.skill == k][-1]
        assert np.linalg.norm(end[:3] - p_goal) < 5e-3
        assert np.linalg.norm(end[:3] - plan.steps[k].goal[0]) > 0.02  # not the old goal


def test_several_contexts_and_simulations_at_once(example):
    task, rel, scenario, kin = example
    field = block_field(scenario, kin)
    avoid = [i for i, s in enumerate(task.skills) if s.role in AVOIDING_ROLES]
    plan = plan_task(task, taus=[s.dmp.tau for s in task.skills], relocation=rel, field=field,
                     skill_scenes={i: 0 for i in avoid})
    alone = simulate_skill_controller(plan, period=DT, max_time_s=12.0)
    from pydrake.systems.analysis import Simulator

    diagram, parts = build_skill_controller(plan, period=DT)
    sims = [Simulator(diagram, diagram.CreateDefaultContext()) for _ in range(2)]
    for sim in sims:
        sim.Initialize()
    for t in np.arange(0.5, 12.0 + 1e-9, 0.5):  # interleaved
        for sim in sims:
            sim.AdvanceTo(t)
    for sim in sims:
        log = parts["logs"]["pose"].FindLog(sim.get_context())
        n = min(log.num_samples(), len(alone.t))
        np.testing.assert_array_equal(log.data()[:, :n].T, alone.pose[:n])


def test_motion_generator_latches_a_stop_until_reset(example):
    from pydrake.systems.analysis import Simulator

    from lfdia_drake.systems.motion_generator import NO_IK, MotionGenerator

    _, _, scenario, kin = example
    q0 = np.array(scenario.initial_position)
    X_ok = kin.fk(q0, "tcp")
    mg = MotionGenerator(kin, q_initial=q0, frame="tcp", period=0.01)
    sim = Simulator(mg)
    ctx = sim.get_mutable_context()
    port = mg.GetInputPort("pose")
    port.FixValue(ctx, X_ok)
    sim.AdvanceTo(0.05)
    assert mg.GetOutputPort("status").Eval(ctx)[0] == 1.0
    from pydrake.math import RigidTransform

    port.FixValue(ctx, RigidTransform(np.array([3.0, 0.0, 0.5])))  # out of reach
    sim.AdvanceTo(0.1)
    held = mg.GetOutputPort("position").Eval(ctx).copy()
    assert mg.GetOutputPort("status").Eval(ctx)[0] == 0.0
    assert mg.GetOutputPort("stop_reason").Eval(ctx)[0] == NO_IK
    X_near = RigidTransform(X_ok.rotation(), X_ok.translation() + [0.01, 0.0, 0.0])
    port.FixValue(ctx, X_near)  # reachable again: the stop stays
    sim.AdvanceTo(0.3)
    assert mg.GetOutputPort("status").Eval(ctx)[0] == 0.0
    np.testing.assert_array_equal(mg.GetOutputPort("position").Eval(ctx), held)
    mg.reset(ctx)
    sim.AdvanceTo(0.4)
    assert mg.GetOutputPort("status").Eval(ctx)[0] == 1.0
    q = mg.GetOutputPort("position").Eval(ctx)
    assert np.linalg.norm(kin.fk(q, "tcp").translation() - X_near.translation()) < 1e-9


def test_without_the_gripper_command_the_dice_stays_on_the_bench(example):
    """The grasp weld follows measurements: fingers that never close carry nothing."""
    import dataclasses

    from lfdia_drake.diagrams.closed_loop import simulate_closed_loop

    task, rel, scenario, kin = example
    field = block_field(scenario, kin)
    avoid = [i for i, s in enumerate(task.skills) if s.role in AVOIDING_ROLES]
    plan = plan_task(task, taus=[s.dmp.tau for s in task.skills], relocation=rel, field=field,
                     skill_scenes={i: 0 for i in avoid}, X_FT=kin.tool_transform("tcp"), workpiece=True,
                     open_width_m=scenario.initial_gripper_opening)
    plan.steps[:] = [dataclasses.replace(s, gripper=()) for s in plan.steps]
    import time

    c0 = time.process_time()
    run = simulate_closed_loop(plan, scenario, kinematics=kin, plant_time_step=0.005, max_time_s=13.0)
    # the run's CPU time: spent, and within this process's CPU time of the whole call (build included)
    assert 0.0 < run.cpu_s <= time.process_time() - c0
    assert run.grasp_events == []
    assert np.all(run.gripper_opening > 0.09)
    p = run.workpiece["p"]
    assert np.linalg.norm(p[-1] - rel.workpiece[0]) < 2e-3  # resting where it stood
    assert run.t[-1] > 12.0 and run.skills[2]["t_start_s"] is not None  # the arm went on to the move


def test_in_region_fraction_is_the_share_of_poses_nearest_to_r_star_poses():
    """The HAP seam against a brute-force nearest pose (|dp| + 0.1 m/rad x angle)."""
    from types import SimpleNamespace

    from lfdia_drake.diagrams.verification import in_region_fraction

    rng = np.random.default_rng(3)
    grid = np.stack(np.meshgrid(*[np.arange(0.0, 0.5, 0.05)] * 3, indexing="ij"), -1).reshape(-1, 3)
    quats = [np.array([1.0, 0, 0, 0]), rot.from_axis_angle([1, 0, 0], np.pi / 2)]
    P = np.repeat(grid, 2, axis=0)
    Q = np.tile(np.array(quats), (len(grid), 1))
    hap = SimpleNamespace(positions=P, quaternions=Q, in_r_star=rng.random(len(P)) < 0.6)
    p = rng.uniform(0.05, 0.4, (40, 3))
    q = np.array([quats[i] for i in rng.integers(0, 2, 40)])
    q = rot.multiply(np.array([rot.from_axis_angle([0, 0, 1], a) for a in rng.normal(0, 0.05, 40)]), q)
    ang = 2 * np.arccos(np.clip(np.abs(q @ Q.T), 0, 1))
    cost = np.linalg.norm(p[:, None] - P[None], axis=2) + 0.1 * ang
    expected = np.mean(hap.in_r_star[np.argmin(cost, axis=1)])
    assert in_region_fraction(hap, p, q) == pytest.approx(expected)
    assert in_region_fraction(None, p, q) is None


def test_the_one_signal_log_gives_each_signal_as_its_own_sink_would():
    """add_signal_log (one Multiplexer and one VectorLogSink for all the closed loop's signals,
    issue 24): each LogRows view equals a VectorLogSink on that port alone, sample for sample."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import VectorLogSink
    from pydrake.trajectories import PiecewisePolynomial
    from pydrake.systems.primitives import TrajectorySource

    from lfdia_drake.diagrams.closed_loop import add_signal_log

    b = DiagramBuilder()
    rng = np.random.default_rng(5)
    t = np.linspace(0.0, 1.0, 11)
    ports = []
    for name, size in (("a", 3), ("b", 1), ("c", 6)):
        src = b.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(t, rng.normal(size=(size, len(t))))))
        ports.append((name, src.get_output_port()))
    logs = add_signal_log(b, ports, 0.01)
    alone = {}
    for name, port in ports:
        alone[name] = b.AddSystem(VectorLogSink(port.size(), 0.01))
        b.Connect(port, alone[name].get_input_port())
    sim = Simulator(b.Build())
    sim.AdvanceTo(0.73)
    root = sim.get_context()
    for name, _ in ports:
        mine, ref = logs[name].FindLog(root), alone[name].FindLog(root)
        assert mine.num_samples() == ref.num_samples() > 70
        np.testing.assert_array_equal(mine.sample_times(), ref.sample_times())
        np.testing.assert_array_equal(mine.data(), ref.data())
