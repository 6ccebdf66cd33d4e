"""Reproduction modes (Section 6.4, NOTES erratum 5), custom taus and the force hook."""

from __future__ import annotations

import numpy as np
import pytest

from lfdia_drake.common.errors import InputError, LfdiaWarning
from lfdia_drake.mtm.skills import TABLE_B5
from lfdia_drake.demonstration.synthetic.generator import generate_pick_and_place
from lfdia_drake.mtm.task import Relocation
from lfdia_drake.mtm.learning import learn_task
from lfdia_drake.mtm.reproduction import ForceHook, collaborative_tau, force_coupling, reproduce

DT = 0.01


@pytest.fixture(scope="module")
def task():
    demo, _ = generate_pick_and_place(seed=5)
    return learn_task(demo, accuracy="low")


def _measured_peaks(run):
    """Peak TCP speed per skill from the output positions (finite differences), m/s."""
    v = np.linalg.norm(np.diff(run.positions, axis=0), axis=1) / np.diff(run.t)
    k = run.skill_index[1:]
    return [float(v[k == i].max()) for i in range(len(run.skills))]


def test_industrial_reproduces_the_demonstrated_durations(task):
    run = reproduce(task, mode="industrial")
    for skill, sr in zip(task.skills, run.skills):
        assert sr.tau_s == skill.dmp.tau
        assert sr.t_end_s - sr.t_start_s == pytest.approx(skill.t_end_s - skill.t_start_s, abs=2 * DT)
    demonstrated = sum(s.t_end_s - s.t_start_s for s in task.skills)
    assert run.duration == pytest.approx(demonstrated, abs=len(task.skills) * 2 * DT)


def test_testing_is_four_times_slower(task):
    ind, test = reproduce(task, mode="industrial"), reproduce(task, mode="testing")
    demonstrated = sum(s.t_end_s - s.t_start_s for s in task.skills)
    assert test.duration == pytest.approx(4 * demonstrated, abs=len(task.skills) * 2 * DT)
    for a, b in zip(ind.skills, test.skills):
        assert b.tau_s == pytest.approx(4 * a.tau_s)
        assert b.peak_speed_m_s == pytest.approx(a.peak_speed_m_s / 4, rel=0.01)


def test_collaborative_speedup_puts_peak_speeds_at_the_caps(task):
    run = reproduce(task, mode="collaborative", allow_speedup=True)
    measured = _measured_peaks(run)
    for sr, v_fd in zip(run.skills, measured):
        cap = TABLE_B5[sr.role].speed_cap_m_s
        assert sr.speed_cap_m_s == cap
        assert sr.peak_speed_m_s <= cap  # the model's velocity
        assert v_fd <= cap  # measured on the output samples
        assert v_fd >= 0.97 * cap  # scaled to the cap, not merely below it
        assert sr.tau_iterations <= 3  # uncoupled: speed scales as 1/tau, one correction suffices


def test_collaborative_default_only_slows_down(task):
    run = reproduce(task, mode="collaborative")
    for skill, sr in zip(task.skills, run.skills):
        assert sr.tau_s >= skill.dmp.tau
        assert sr.peak_speed_m_s <= TABLE_B5[sr.role].speed_cap_m_s
        if skill.demonstrated["peak_speed_m_s"] < 0.5 * TABLE_B5[sr.role].speed_cap_m_s:
            assert sr.tau_s == skill.dmp.tau


def test_collaborative_cap_holds_after_relocation(task):
    reloc = Relocation(workpiece=(task.objects["workpiece"][0] + [-0.2, 0.15, 0.0], task.objects["workpiece"][1]))
    run = reproduce(task, mode="collaborative", relocation=reloc)
    for sr, v in zip(run.skills, _measured_peaks(run)):
        assert v <= TABLE_B5[sr.role].speed_cap_m_s


def test_collaborative_cap_includes_the_coupling_deviation(task):
    # a contact pushing along +x during positioning adds 0.002 m/s/N * 30 N = 0.06 m/s of its own
    wrench = lambda t, p, q: np.array([30.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # noqa: E731
    run = reproduce(task, mode="collaborative", wrench=wrench)
    k = task.names.index("position")
    sr = run.skills[k]
    assert sr.peak_speed_m_s <= 0.10
    assert _measured_peaks(run)[k] <= 0.10
    assert np.abs(sr.rollout.coupling_velocity).max() > 0  # the hook acted


def test_collaborative_warns_when_the_coupling_alone_exceeds_the_cap(task):
    k = task.names.index("position")
    skill = task.skills[k]
    push = force_coupling(lambda t, p, q: np.array([0.0, 0.0, 100.0, 0, 0, 0]), ForceHook())  # 0.2 m/s alone
    with pytest.warns(LfdiaWarning, match="still above the cap"):
        collaborative_tau(skill.dmp, 0.10, dt=DT, coupling=push, p_start=skill.X_WStart[0],
                          q_start=skill.X_WStart[1], p_goal=skill.X_WGoal[0], q_goal=skill.X_WGoal[1])


def test_custom_taus(task):
    taus = [1.5 * s.dmp.tau for s in task.skills]
    run = reproduce(task, taus=taus)
    assert run.mode == "custom"
    np.testing.assert_allclose([s.tau_s for s in run.skills], taus)
    with pytest.raises(InputError, match="6 positive durations"):
        reproduce(task, taus=taus[:-1])
    with pytest.raises(InputError, match="6 positive durations"):
        reproduce(task, taus=[-1.0] * 6)
    with pytest.raises(InputError, match="mode must be one of"):
        reproduce(task, mode="turbo")


def test_force_hook_steady_state_in_closed_form(task):
    """Constant force f: translational steady state offset D tau A f / K from the goal."""
    k = task.names.index("position")
    skill = task.skills[k]
    hook = ForceHook(translation_m_per_s_per_n=0.001)
    f = np.array([0.0, 0.0, 5.0])  # N, the part pushes the TCP up
    coupling = force_coupling(lambda t, p, q: np.concatenate([f, np.zeros(3)]), hook)
    dmp = skill.dmp
    r = dmp.rollout(dt=DT, duration=6 * dmp.tau, coupling=coupling, p_start=skill.X_WStart[0],
                    q_start=skill.X_WStart[1], p_goal=skill.X_WGoal[0], q_goal=skill.X_WGoal[1])
    K, D = dmp.stiffness[:3], dmp.damping[:3]
    expected = D * dmp.tau * hook.translation_m_per_s_per_n * f / K
    np.testing.assert_allclose(r.positions[-1] - skill.X_WGoal[0], expected, atol=2e-5)


def test_force_hook_is_off_by_default_and_acts_only_in_positioning(task):
    plain = reproduce(task)
    assert all(np.abs(s.rollout.coupling_velocity).max() == 0 for s in plain.skills)
    pushed = reproduce(task, wrench=lambda t, p, q: np.array([0.0, 0.0, 10.0, 0.0, 0.0, 0.0]))
    k = task.names.index("position")
    for i, (a, b) in enumerate(zip(plain.skills, pushed.skills)):
        moved = np.abs(b.rollout.positions - a.rollout.positions).max()
        if i < k:
            assert moved == 0.0
        elif i == k:
            assert b.rollout.positions[-1, 2] > a.rollout.positions[-1, 2] + 1e-4  # yields upwards
