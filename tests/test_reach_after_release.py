"""The reach after a release does not come back towards the released part, and the
report's per-skill deviation fields agree with an independent computation (issue 13)."""

import warnings

import numpy as np
import pytest

from lfdia_drake.data import example_path
from lfdia_drake.demonstration.csv_format import read_demonstration
from lfdia_drake.mtm.learning import learn_task
from lfdia_drake.mtm.output import rollout_report
from lfdia_drake.mtm.reproduction import reproduce
from lfdia_drake.mtm.task import Relocation

from .handwritten_demo import handwritten_pick_and_place

NOISE_M = 5e-4  # the demonstrations' tracking noise: 0.5 mm (shipped), 0.3 mm (hand-written)


def _learn(demo, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return learn_task(demo, **kw)


@pytest.fixture(scope="module", params=["shipped", "hand-written"])
def case(request):
    demo = (read_demonstration(example_path("pick_and_place.csv")) if request.param == "shipped"
            else handwritten_pick_and_place(seed=3))
    task = _learn(demo)
    return demo, task, reproduce(task, mode="industrial")


def _released_part(demo):
    """Where the part rests after the release: the recorded workpiece over the last 0.5 s."""
    return demo.body("workpiece").positions[demo.t >= demo.t[-1] - 0.5].mean(axis=0)


def _demonstrated_at(demo, skill, t_into):
    return np.column_stack([np.interp(skill.t_start_s + t_into, demo.t, demo.device.positions[:, j])
                            for j in range(3)])


def _skill(run, k):
    m = run.skill_index == k
    return run.t[m] - run.skills[k].t_start_s, run.positions[m]


def test_reach_after_release_retreats_without_speed_spike_and_tracks_every_skill(case):
    demo, task, run = case
    k_open = next(k for k, s in enumerate(task.skills) if any(g.action == "open" for g in s.gripper))
    assert [s.role for s in task.skills[k_open + 1:]] == ["reach_final"]
    part = _released_part(demo)
    for k, skill in enumerate(task.skills):
        t, p = _skill(run, k)
        inside = t <= skill.t_end_s - skill.t_start_s
        worst = np.linalg.norm(p[inside] - _demonstrated_at(demo, skill, t[inside]), axis=1).max()
        assert worst < 5e-3, (k, skill.name, worst)  # was 14 / 3 / 9 / 2 / 2 / 40 mm on the shipped one
        if k > k_open:
            gap = np.linalg.norm(p - part, axis=1)
            assert np.max(np.maximum.accumulate(gap) - gap) < NOISE_M  # the distance never falls back
            # no speed spike: the peak is the demonstrated one (0.1 s moving average of the recording)
            inside_d = (demo.t >= skill.t_start_s) & (demo.t <= skill.t_end_s)
            smooth = np.column_stack([np.convolve(demo.device.positions[inside_d, j], np.ones(10) / 10, "valid")
                                      for j in range(3)])
            v_dem = np.linalg.norm(np.diff(smooth, axis=0), axis=1).max() / 0.01
            v_rep = np.linalg.norm(np.diff(p, axis=0), axis=1).max() / 0.01
            assert v_rep < 1.1 * v_dem, (v_rep, v_dem)


def test_the_table_b5_basis_count_is_what_brought_the_reach_back(case):
    # the same task with Table B.5's sigma T (5 RBFs for a 4 to 5 s reach): it comes back towards the part
    demo, _, _ = case
    task = _learn(demo, phase_floor=False)
    run = reproduce(task, mode="industrial")
    _, p = _skill(run, len(task.skills) - 1)
    gap = np.linalg.norm(p - _released_part(demo), axis=1)
    assert np.max(np.maximum.accumulate(gap) - gap) > 10 * NOISE_M
    report = rollout_report(task, run, demo=demo)
    assert report["skills_moving_towards_released_object"] == [f"{len(task.skills) - 1}:reach"]


def test_report_deviation_fields_against_a_world_frame_computation(case):
    demo, task, run = case
    report = rollout_report(task, run, demo=demo)
    assert report["schema"]["version"] == 2 and report["skills_moving_towards_released_object"] == []
    wp, ap = demo.body("workpiece").positions, demo.body("assembly_point").positions
    objects = {"workpiece": wp[0], "assembly_point": ap.mean(axis=0), "workpiece_final": _released_part(demo)}
    for k, (skill, rec) in enumerate(zip(task.skills, report["skills"])):
        d = rec["deviation"]
        t, p = _skill(run, k)
        inside = t <= skill.t_end_s - skill.t_start_s + 1e-9
        e = p[inside] - _demonstrated_at(demo, skill, t[inside])
        i = int(np.argmax(np.linalg.norm(e, axis=1)))
        assert d["max_m"] == pytest.approx(np.linalg.norm(e[i]), abs=1e-9)
        assert d["t_s"] == pytest.approx(t[inside][i], abs=1e-9)
        np.testing.assert_allclose(d["vector_m"], e[i], atol=1e-9)
        o = objects[d["reference_object"]]
        assert d["reference_object"] == (["workpiece"] * 2 + ["assembly_point"] * 3 + ["workpiece_final"])[k]
        r = _demonstrated_at(demo, skill, t[inside][i:i + 1])[0] - o
        assert d["distance_to_object_m"] == pytest.approx(np.linalg.norm(r), abs=1e-3)  # rest poses vs raw samples
        # signed: to first order, how much nearer (negative) the object the reproduction is than demonstrated
        assert d["along_object_direction_m"] == pytest.approx(np.linalg.norm(r + e[i]) - np.linalg.norm(r),
                                                              abs=1e-4 + d["max_m"] ** 2 / np.linalg.norm(r))
        if k == len(task.skills) - 1:
            gap = np.linalg.norm(p - task.objects["workpiece_final"][0], axis=1)
            assert d["approach_to_released_object_m"] == pytest.approx(np.max(np.maximum.accumulate(gap) - gap))
            assert d["moves_towards_released_object"] is False
        else:
            assert d["approach_to_released_object_m"] is None and d["moves_towards_released_object"] is None


def test_deviation_is_measured_relative_to_the_moved_objects(case):
    # everything shifted by the same vector: the CDMP paths shift with it, so the deviations
    # (in the objects' frames, at equal phase) are those of the unmoved scene, in collaborative mode too
    demo, task, run = case
    shift = np.array([0.04, -0.03, 0.02])
    moved = Relocation(**{n: (task.objects[n][0] + shift, task.objects[n][1]) for n in ("workpiece", "assembly_point")},
                       start=(task.start[0] + shift, task.start[1]), end=(task.end[0] + shift, task.end[1]))
    base = rollout_report(task, run, demo=demo)["skills"]
    for mode in ("industrial", "collaborative"):
        rep = rollout_report(task, reproduce(task, mode=mode, relocation=moved), relocation=moved, demo=demo)
        for a, b in zip(base, rep["skills"]):
            assert b["deviation"]["max_m"] == pytest.approx(a["deviation"]["max_m"], abs=2e-4)
            assert b["deviation"]["along_object_direction_m"] == pytest.approx(
                a["deviation"]["along_object_direction_m"], abs=2e-4)
    assert rollout_report(task, run)["skills"][0]["deviation"] is None  # no demonstration, no deviation
