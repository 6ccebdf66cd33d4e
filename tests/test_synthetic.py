"""Synthetic demonstrations: minimum-jerk helpers, generator properties, shipped files, CLI."""

from __future__ import annotations

import json
import re
import shlex

import numpy as np
import pytest

from lfdia_drake.common import rotations
from lfdia_drake.cli import main as lfdia_main
from lfdia_drake.data import DEMONSTRATIONS, example_path, list_examples
from lfdia_drake.demonstration.csv_format import read_demonstration
from lfdia_drake.common.errors import InputError
from lfdia_drake.demonstration.synthetic.minimum_jerk import bump, min_jerk, min_jerk_rate, pose_segment, slerp
from lfdia_drake.demonstration.synthetic.generator import ELEMENTS, SyntheticParams, generate_pick_and_place
from lfdia_drake.demonstration.synthetic.plan import DICE_EDGE


@pytest.fixture(scope="module")
def main_demo():
    return generate_pick_and_place(seed=11)


def _speed(demo):
    return np.linalg.norm(np.diff(demo.device.positions, axis=0), axis=1) * demo.sample_rate


# -- helpers ---------------------------------------------------------------------------
def test_minimum_jerk_profile_rests_at_both_ends():
    u = np.linspace(0.0, 1.0, 2001)
    s = min_jerk(u)
    assert s[0] == 0.0 and s[-1] == 1.0 and np.all(np.diff(s) >= 0)
    np.testing.assert_allclose(np.gradient(s, u), min_jerk_rate(u), atol=1e-5)
    assert min_jerk_rate(0.0) == 0.0 and min_jerk_rate(1.0) == 0.0
    acc = np.gradient(np.gradient(s, u), u)
    assert abs(acc[2]) < 0.1 and abs(acc[-3]) < 0.1 and acc.max() > 5.0  # s'' = 60 u near 0
    b = bump(u)
    assert b[0] == 0.0 and b[-1] == 0.0 and b[1000] == pytest.approx(1.0)
    assert np.gradient(b, u)[1] < 1e-4


def test_slerp_and_pose_segment_endpoints():
    q0 = rotations.from_rpy(np.pi, 0.0, 0.2)
    q1 = rotations.from_rpy(np.pi - 0.1, 0.05, 1.0)
    s = np.linspace(0, 1, 11)
    q = slerp(q0, q1, s)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0)
    angles = rotations.angle_between(q0, q)
    np.testing.assert_allclose(angles, s * rotations.angle_between(q0, q1), atol=1e-9)
    u = np.linspace(0, 1, 1001)
    p, q = pose_segment(u, [0, 0, 0], [0.3, 0.1, -0.1], q0, q1, lift=0.05, tilt=[0.1, 0, 0],
                        xy_window=(0.2, 1.0), rot_window=(0.0, 0.8))
    np.testing.assert_allclose(p[0], [0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(p[-1], [0.3, 0.1, -0.1], atol=1e-15)
    assert rotations.angle_between(q[-1], q1) < 1e-9 and rotations.angle_between(q[0], q0) < 1e-9
    v = np.linalg.norm(np.diff(p, axis=0), axis=1) / (u[1] - u[0])
    assert v[0] < 1e-4 and v[-1] < 1e-4 and v.max() > 0.3
    assert p[:200, :2].max() == 0.0  # horizontal motion waits for its window


# -- generator --------------------------------------------------------------------------
def test_duration_rate_bodies_and_intervals(main_demo):
    demo, truth = main_demo
    assert demo.body_names == ("device", "workpiece", "assembly_point")
    assert demo.sample_rate == pytest.approx(100.0) and 27.0 < demo.duration < 34.0
    assert [n for n, _, _ in truth.intervals] == list(ELEMENTS)
    assert truth.intervals[0][1] == truth.motion_start == pytest.approx(1.0)
    assert truth.intervals[-1][2] == truth.motion_end < demo.t[-1]
    for (_, a0, a1), (_, b0, _) in zip(truth.intervals, truth.intervals[1:]):
        assert a0 < a1 == b0
    grasp = dict((n, (a, b)) for n, a, b in truth.intervals[1:5])
    assert grasp["grasp"][0] < truth.grasp_time < grasp["grasp"][1]
    assert grasp["release"][0] < truth.release_time < grasp["release"][1]
    json.dumps(truth.to_dict())  # JSON ready


def test_device_rests_at_pauses_and_segment_ends(main_demo):
    demo, truth = main_demo
    clean = truth.clean
    speed = _speed(clean)
    assert len(truth.pauses) == 5
    for a, b in truth.pauses:
        inside = (clean.t >= a) & (clean.t <= b)
        assert np.ptp(clean.device.positions[inside], axis=0).max() < 1e-12
        i = int(np.searchsorted(clean.t, a))  # velocity into the pause
        assert speed[i - 2] < 2e-3
    assert speed.max() > 0.1  # it does move at human pace
    assert speed.max() < 0.6


def test_workpiece_rests_is_carried_and_ends_on_the_jig(main_demo):
    demo, truth = main_demo
    c = truth.clean
    wp, dev = c.body("workpiece"), c.device
    before = c.t < truth.grasp_time
    after = c.t >= truth.release_time
    for mask in (before, after):
        assert np.ptp(wp.positions[mask], axis=0).max() == 0.0
        assert np.ptp(wp.quaternions[mask], axis=0).max() == 0.0
    np.testing.assert_allclose(wp.positions[0], truth.workpiece_start[0])
    # rigid carry: the workpiece pose in the device frame is constant while held
    held = ~before & ~after
    R = rotations.to_rotation_matrix(dev.quaternions[held])
    rel_p = np.einsum("nji,nj->ni", R, wp.positions[held] - dev.positions[held])
    rel_q = rotations.multiply(rotations.conjugate(dev.quaternions[held]), wp.quaternions[held])
    assert np.ptp(rel_p, axis=0).max() < 1e-12
    assert rotations.angle_between(rel_q[0], rel_q).max() < 1e-7
    assert np.linalg.norm(dev.positions[held][0] - wp.positions[held][0]) < 0.01  # grasped near its centre
    assert wp.positions[:, 2].min() >= DICE_EDGE / 2 - 1e-12  # never through the table
    # final pose: seated in the recess, aligned up to the dice's quarter-turn symmetry
    ap_p, ap_q = truth.assembly_point
    R_ap = rotations.to_rotation_matrix(ap_q)
    local = R_ap.T @ (wp.positions[-1] - ap_p)
    assert np.abs(local[:2]).max() < 0.002 and local[2] == pytest.approx(DICE_EDGE / 2, abs=1e-12)
    yaw = np.degrees(rotations.angle_between(ap_q, wp.quaternions[-1]))
    assert min(yaw % 90.0, 90.0 - yaw % 90.0) < 2.0
    np.testing.assert_allclose(truth.workpiece_final[0], wp.positions[-1], atol=1e-12)
    # the noisy recording agrees with the truth
    tail = demo.t > demo.t[-1] - 2.0
    np.testing.assert_allclose(np.median(demo.body("workpiece").positions[tail], axis=0), wp.positions[-1], atol=5e-4)


def test_gripper_signal_matches_instants(main_demo):
    demo, truth = main_demo
    closed = (demo.t >= truth.grasp_time) & (demo.t < truth.release_time)
    np.testing.assert_array_equal(demo.gripper, closed.astype(float))
    demo2, _ = generate_pick_and_place(seed=11, gripper_signal=False)
    assert demo2.gripper is None
    np.testing.assert_array_equal(demo2.device.positions, demo.device.positions)


@pytest.mark.parametrize("sigma_p, sigma_r", [(0.0005, 0.002), (0.001, 0.004)])
def test_noise_level_is_as_requested(sigma_p, sigma_r):
    demo, truth = generate_pick_and_place(seed=5, noise_position=sigma_p, noise_orientation=sigma_r)
    for name in demo.body_names:
        err = demo.body(name).positions - truth.clean.body(name).positions
        np.testing.assert_allclose(err.std(axis=0), sigma_p, rtol=0.08)
        dq = rotations.multiply(demo.body(name).quaternions, rotations.conjugate(truth.clean.body(name).quaternions))
        rv = rotations.quaternion_to_rotation_vector(dq)
        np.testing.assert_allclose(rv.std(axis=0), sigma_r, rtol=0.08)
    # noise-free option
    quiet, t2 = generate_pick_and_place(seed=5, noise_position=0.0, noise_orientation=0.0)
    np.testing.assert_array_equal(quiet.device.positions, t2.clean.device.positions)


def test_seeds_reproduce_and_streams_are_independent():
    a, ta = generate_pick_and_place(seed=4)
    b, _ = generate_pick_and_place(seed=4)
    c, tc = generate_pick_and_place(seed=5)
    np.testing.assert_array_equal(a.device.positions, b.device.positions)
    np.testing.assert_array_equal(a.gripper, b.gripper)
    assert not np.allclose(ta.workpiece_start[0], tc.workpiece_start[0])
    d, td = generate_pick_and_place(seed=4, noise_position=0.002)  # same scene and timing
    np.testing.assert_array_equal(td.workpiece_start[0], ta.workpiece_start[0])
    assert td.intervals == ta.intervals
    np.testing.assert_array_equal(td.clean.device.positions, ta.clean.device.positions)


def test_given_placements_speed_and_stop_pauses():
    _, t = generate_pick_and_place(seed=1, workpiece_pose=(0.4, -0.2, 30.0), assembly_pose=(0.5, 0.25, 0.0),
                                   table_z=0.1)
    np.testing.assert_allclose(t.workpiece_start[0], [0.4, -0.2, 0.1 + DICE_EDGE / 2])
    assert np.degrees(rotations.angle_between(t.workpiece_start[1], [1, 0, 0, 0])) == pytest.approx(30.0)
    np.testing.assert_allclose(t.assembly_point[0], [0.5, 0.25, 0.11])
    slow, ts = generate_pick_and_place(seed=1)
    fast, tf = generate_pick_and_place(seed=1, speed=2.0, pause_range=(0.0, 0.0), rest=0.5)
    assert (tf.motion_end - tf.motion_start) < 0.55 * (ts.motion_end - ts.motion_start)
    _, stops = generate_pick_and_place(seed=1, stop_pauses=True)
    assert min(b - a for a, b in stops.pauses) >= 0.5
    assert max(b - a for a, b in ts.pauses) < 1.6  # short pauses plus gripper dwell


def test_jerk_disturbance_during_move():
    demo, truth = generate_pick_and_place(seed=8, noise_position=0.0, noise_orientation=0.0)
    smooth, _ = generate_pick_and_place(seed=8, noise_position=0.0, noise_orientation=0.0, jerk_amplitude=0.0)
    a, b = truth.events["jerk"]
    move = [iv for iv in truth.intervals if iv[0] == "move"][0]
    assert move[1] < a < b < move[2] and b - a == pytest.approx(0.2)
    dev = np.linalg.norm(demo.device.positions - smooth.device.positions, axis=1)
    inside = (demo.t > a) & (demo.t < b)
    assert 0.0039 < dev[inside].max() <= 0.004 + 1e-12 and dev[~inside].max() < 1e-12
    wp_dev = np.linalg.norm(demo.body("workpiece").positions - smooth.body("workpiece").positions, axis=1)
    assert wp_dev[inside].max() > 0.002  # the carried workpiece shakes too


def test_failed_first_approach():
    demo, truth = generate_pick_and_place(seed=2, failed_approach=True)
    a, b = truth.events["failed_approach"]
    reach = truth.intervals[0]
    assert reach[0] == "reach" and reach[1] <= a < b < reach[2]
    c = truth.clean
    dist = np.linalg.norm(c.device.positions - c.body("workpiece").positions, axis=1)
    during = (c.t >= a) & (c.t <= b)
    assert dist[during].min() < 0.07
    k_away = np.flatnonzero(during)[-1]
    assert dist[k_away] > 0.12  # backed off
    assert np.ptp(c.body("workpiece").positions[c.t < truth.grasp_time], axis=0).max() == 0.0
    assert np.all(demo.gripper[c.t < truth.grasp_time] == 0.0)


def test_no_grasp_variant():
    demo, truth = generate_pick_and_place(seed=3, grasp=False)
    assert truth.intervals == [] and truth.grasp_time is None and truth.release_time is None
    assert np.ptp(truth.clean.body("workpiece").positions, axis=0).max() == 0.0
    assert np.all(demo.gripper == 0.0)
    assert np.ptp(truth.clean.device.positions, axis=0).max() > 0.2  # it wanders
    assert "jerk" not in truth.events


def test_reachable_and_above_table():
    for seed in range(6):
        demo, truth = generate_pick_and_place(seed=seed, failed_approach=seed % 2 == 1)
        p = truth.clean.device.positions
        assert np.linalg.norm(p, axis=1).max() < 0.8  # UR5e reach is 0.85 m
        assert p[:, 2].min() > 0.03 and p[:, 0].min() > 0.2
        tool_z = rotations.to_rotation_matrix(truth.clean.device.quaternions)[:, :, 2]
        assert tool_z[:, 2].max() < -0.95  # tool keeps pointing down (small tilts only)


def test_invalid_parameters():
    with pytest.raises(InputError, match="speed must be > 0"):
        SyntheticParams(speed=0.0)
    with pytest.raises(InputError, match="noise_position must be >= 0"):
        SyntheticParams(noise_position=-1.0)
    with pytest.raises(InputError, match="pause_range"):
        SyntheticParams(pause_range=(1.0, 0.5))
    with pytest.raises(InputError, match="workpiece_pose must be three"):
        SyntheticParams(workpiece_pose=(0.4, 0.1))
    with pytest.raises(InputError, match="at least min_separation"):
        generate_pick_and_place(workpiece_pose=(0.4, 0.0, 0.0), assembly_pose=(0.45, 0.0, 0.0))
    with pytest.raises(TypeError):
        generate_pick_and_place(sed=3)


# -- shipped files and CLI --------------------------------------------------------------
def _readme_commands():
    text = (DEMONSTRATIONS / "README.md").read_text()
    return [shlex.split(line)[1:] for line in text.splitlines() if line.startswith("lfdia generate-demo")]


def test_shipped_files_are_reproduced_by_their_documented_commands(tmp_path, capsys):
    commands = _readme_commands()
    shipped = set()
    for argv in commands:
        k = argv.index("--out")
        name = argv[k + 1].rsplit("/", 1)[-1]
        shipped.add(name)
        argv[k + 1] = str(tmp_path / name)
        assert lfdia_main(argv) == 0
        assert (tmp_path / name).read_bytes() == example_path(name).read_bytes(), name
    assert shipped == set(list_examples()) == {
        "pick_and_place.csv", "pick_and_place_failed_approach.csv", "pick_and_place_no_gripper.csv"}
    assert read_demonstration(example_path("pick_and_place_no_gripper")).gripper is None


def test_example_path_errors():
    assert example_path("pick_and_place") == example_path("pick_and_place.csv")
    with pytest.raises(InputError, match=r"no example demonstration 'nope'.*pick_and_place.csv"):
        example_path("nope")
    with pytest.raises(InputError):
        example_path("../README.md")


def test_cli_generate_with_truth_and_inspect(tmp_path, capsys):
    out, truth = tmp_path / "d.csv", tmp_path / "truth.json"
    assert lfdia_main(["generate-demo", "--out", str(out), "--seed", "9", "--noise-mm", "1", "--jerk-mm", "0",
                       "--workpiece", "0.45,-0.2,0.04,10", "--truth", str(truth)]) == 0
    data = json.loads(truth.read_text())
    assert data["schema"]["name"] == "lfdia.synthetic_truth"
    assert [i[0] for i in data["intervals"]] == list(ELEMENTS)
    assert data["params"]["noise_position"] == pytest.approx(0.001) and data["params"]["jerk_amplitude"] == 0.0
    np.testing.assert_allclose(data["workpiece_start"]["p"][:2], [0.45, -0.2])
    capsys.readouterr()
    assert lfdia_main(["inspect-demo", str(out)]) == 0
    text = capsys.readouterr().out
    assert re.search(r"samples:\s+\d+", text) and "median rate 100.00 Hz" in text
    for word in ("device", "workpiece", "assembly_point", "gripper:  closed", "issues:   none"):
        assert word in text
    bad = tmp_path / "bad.csv"
    bad.write_text("t,device.x\n0,1\n")
    assert lfdia_main(["inspect-demo", str(bad)]) == 2
    assert "body 'device' has only some of its columns" in capsys.readouterr().err
