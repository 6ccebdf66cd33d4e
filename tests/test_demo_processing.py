"""Demonstration processing (Section 6.2): synchronisation, resampling, crop, verification plot."""

from __future__ import annotations

import numpy as np
import pytest

from lfdia_drake.common import rotations as rot
from lfdia_drake.demonstration.processing import (
    TrackedSeries, crop_stationary, motion_span, plot_verification, resample_uniform, slerp_series, synchronize,
)
from lfdia_drake.demonstration import BodyTrajectory, Demonstration
from lfdia_drake.common.errors import DemonstrationError, InputError
from lfdia_drake.demonstration.synthetic.generator import generate_pick_and_place


def _truth_pose(t):
    """A smooth body motion known in closed form: p (n,3) m and q (n,4)."""
    p = np.stack([0.3 + 0.1 * np.sin(t), 0.05 * t, 0.2 + 0.02 * np.cos(2 * t)], axis=1)
    q = rot.from_axis_angle(np.broadcast_to([0.0, 0.0, 1.0], (len(t), 3)), 0.3 * t)
    return p, q


def test_synchronize_different_rates_and_dropped_samples():
    rng = np.random.default_rng(0)
    t_dev = np.arange(0.0, 5.0, 1 / 120.0)
    t_dev = np.delete(t_dev, rng.choice(len(t_dev), 40, replace=False))  # dropped samples
    t_wp = 0.013 + np.arange(0.0, 4.9, 1 / 50.0)
    series = {"device": TrackedSeries(t_dev, *_truth_pose(t_dev)), "workpiece": TrackedSeries(t_wp, *_truth_pose(t_wp))}
    grip_t = np.array([0.0, 2.0, 3.5])
    demo = synchronize(series, gripper=(grip_t, np.array([0.0, 1.0, 0.0])))
    assert demo.sample_rate == pytest.approx(120.0, rel=1e-6)
    assert demo.t[0] == pytest.approx(t_wp[0]) and demo.t[-1] <= min(t_dev[-1], t_wp[-1]) + 1e-12
    np.testing.assert_allclose(np.diff(demo.t), 1 / 120.0, rtol=1e-9)
    for name in ("device", "workpiece"):
        p, q = _truth_pose(demo.t)
        # linear interpolation of a smooth motion over <= 1/50 s: error below 0.1 mm and 0.01 deg
        assert np.abs(demo.body(name).positions - p).max() < 1e-4
        assert np.degrees(rot.angle_between(demo.body(name).quaternions, q)).max() < 0.01
    expected = np.where((demo.t >= 2.0) & (demo.t < 3.5), 1.0, 0.0)
    np.testing.assert_array_equal(demo.gripper, expected)


def test_synchronize_marks_long_gaps_not_visible():
    t = np.arange(0.0, 3.0, 0.01)
    keep = (t < 1.0) | (t > 1.5)
    demo = synchronize({"device": TrackedSeries(t[keep], *_truth_pose(t[keep]))}, rate=100.0, max_gap_s=0.1)
    vis = demo.device.visible
    assert vis is not None
    lost = demo.t[~vis]
    assert lost.min() > 0.99 and lost.max() < 1.51


def test_slerp_series_halfway():
    q0 = rot.from_rpy(0.0, 0.0, 0.0)
    q1 = rot.from_rpy(0.0, 0.0, 1.0)
    q = slerp_series([0.0, 1.0], np.stack([q0, q1]), [0.5])
    assert np.degrees(rot.angle_between(q[0], rot.from_rpy(0.0, 0.0, 0.5))) < 1e-9


def test_resample_uniform_restores_dropped_rows_and_lost_tracking():
    demo, _ = generate_pick_and_place(seed=2, noise_position=0.0, noise_orientation=0.0)
    keep = np.ones(demo.n_samples, bool)
    keep[500:520] = False
    keep[1500] = False
    vis = np.ones(demo.n_samples, bool)
    vis[2000:2005] = False
    wp = demo.body("workpiece")
    bodies = {"device": demo.device, "workpiece": BodyTrajectory(wp.positions, wp.quaternions, vis),
              "assembly_point": demo.body("assembly_point")}
    gappy = Demonstration(demo.t, bodies, demo.gripper).take(np.flatnonzero(keep))
    fixed = resample_uniform(gappy)
    assert fixed.n_samples == demo.n_samples
    np.testing.assert_allclose(fixed.t, demo.t, atol=1e-9)
    # the dropped 0.2 s are interpolated within the motion's curvature (< 1 mm), the rest is exact
    assert np.abs(fixed.device.positions - demo.device.positions).max() < 1e-3
    assert np.abs(fixed.device.positions[keep] - demo.device.positions[keep]).max() < 1e-9
    assert resample_uniform(demo) is demo


def test_crop_removes_stationary_ends():
    for seed, kw in ((1, {}), (4, {"speed": 2.0}), (7, {"stop_pauses": True})):
        demo, truth = generate_pick_and_place(seed=seed, **kw)
        cropped, crop = crop_stationary(demo)
        assert crop.bodies["assembly_point"] is None  # the jig never moves
        assert cropped.t[0] == crop.t_start and cropped.t[-1] == crop.t_end
        clean = truth.clean.device.positions
        i0, i1 = np.searchsorted(demo.t, [crop.t_start, crop.t_end])
        # the crop lies where the true device has moved less than 2 mm from its rest, and inside the rests
        assert np.linalg.norm(clean[i0] - clean[0]) < 2e-3
        assert np.linalg.norm(clean[i1] - clean[-1]) < 2e-3
        assert crop.t_start >= truth.motion_start - 0.05 and crop.t_end <= truth.motion_end + 0.05


def test_verification_plot_is_written(tmp_path):
    demo, _ = generate_pick_and_place(seed=2)
    crop = motion_span(demo)
    path = plot_verification(demo, crop, tmp_path / "demo.png")
    assert path.stat().st_size > 10_000


def test_bad_series_are_reported():
    t = np.arange(0.0, 1.0, 0.01)
    p, q = _truth_pose(t)
    with pytest.raises(InputError, match="must contain 'device'"):
        synchronize({"workpiece": TrackedSeries(t, p, q)})
    bad = p.copy()
    bad[5, 1] = np.nan
    with pytest.raises(InputError, match="'device': positions has NaN"):
        synchronize({"device": TrackedSeries(t, bad, q)})
    with pytest.raises(InputError, match="share no time span"):
        synchronize({"device": TrackedSeries(t, p, q), "workpiece": TrackedSeries(t + 5.0, p, q)})
    with pytest.raises(InputError, match="increase strictly"):
        synchronize({"device": TrackedSeries(t[::-1], p, q)})


def test_nothing_moving_cannot_be_cropped():
    t = np.arange(200) / 100.0
    still = BodyTrajectory(np.tile([0.3, 0.0, 0.3], (200, 1)), np.tile([1.0, 0.0, 0.0, 0.0], (200, 1)))
    with pytest.raises(DemonstrationError, match="no tracked body moves"):
        motion_span(Demonstration(t, {"device": still}))
