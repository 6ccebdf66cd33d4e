"""Segmentation into MTM-1 skills against the generator's ground truth.

Ground truth (lfdia_drake.demonstration.synthetic.generator): element intervals run from the first
to the last motion and neighbours meet mid-pause. Tolerances on the five
transitions, stated and measured (max over 40 seeds per variant, seeds
100..139, at the time of writing): 0.25 s at speed >= 1 with the default
0.5 mm / 0.11 deg tracking noise (measured <= 0.21 s); 0.5 s at speed 0.5
(measured 0.43 s) and with 4x noise (2 mm / 0.34 deg; measured 0.57 s -> 0.6 s).
The detection lag grows with slowness: a transition is a rest, and a slow
minimum-jerk motion leaves it imperceptibly.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from lfdia_drake.demonstration import BodyTrajectory, Demonstration
from lfdia_drake.common.errors import DemonstrationError, LfdiaWarning, SegmentationError
from lfdia_drake.mtm.segmentation import SEQUENCE, SegmentationSettings, distances, segment
from lfdia_drake.demonstration.synthetic.generator import generate_pick_and_place

TOL = 0.25  # s
VARIANTS = [  # (label, generator overrides, seeds, tolerance s)
    ("default", {}, range(0, 8), TOL),
    ("fast x2", {"speed": 2.0}, range(10, 13), TOL),
    ("slow x0.5", {"speed": 0.5}, range(20, 23), 0.5),
    ("noisy x4", {"noise_position": 0.002, "noise_orientation": 0.006}, range(30, 33), 0.6),
    ("no pauses", {"pause_range": (0.0, 0.0)}, range(40, 43), TOL),
    ("long pauses", {"pause_range": (0.4, 0.8)}, range(43, 46), TOL),
    ("failed approach", {"failed_approach": True}, range(50, 54), TOL),
    ("no gripper signal", {"gripper_signal": False}, range(60, 64), TOL),
    ("placements", {"table_z": 0.1, "bounds_x": (0.2, 0.7), "bounds_y": (-0.5, 0.5)}, range(70, 73), TOL),
    ("50 Hz", {"rate": 50.0}, range(80, 82), TOL),
]
CASES = [(label, kw, seed, tol) for label, kw, seeds, tol in VARIANTS for seed in seeds]


def _true_boundaries(truth):
    return np.array([b for _, _, b in truth.intervals[:-1]])


def _pause_holding(truth, t):
    return next(p for p in truth.pauses if p[0] <= t <= p[1])


@pytest.mark.parametrize("label,kw,seed,tol", CASES, ids=[f"{c[0]}-{c[2]}" for c in CASES])
def test_auto_recovers_true_transitions(label, kw, seed, tol):
    demo, truth = generate_pick_and_place(seed=seed, **kw)
    seg = segment(demo, "auto")
    assert seg.fallback_reason is None
    assert seg.names == SEQUENCE
    err = np.abs(np.array(seg.boundaries) - _true_boundaries(truth))
    assert err.max() <= tol, f"{label} seed {seed}: transition errors {np.round(err, 3)} s"
    # intervals contiguous and the motion span within 1 s of the truth (lag of a gentle start)
    for a, b in zip(seg.intervals, seg.intervals[1:]):
        assert a.t_end == b.t_start
    assert abs(seg.intervals[0].t_start - truth.motion_start) < 1.0
    assert abs(seg.intervals[-1].t_end - truth.motion_end) < 1.0
    # gripper instants: from the signal to one sample; from distances inside the right half of the dwell
    if demo.gripper is not None:
        assert seg.gripper_source == "signal"
        assert abs(seg.grasp_time - truth.grasp_time) <= 1.0 / demo.sample_rate + 1e-9
        assert abs(seg.release_time - truth.release_time) <= 1.0 / demo.sample_rate + 1e-9
    else:
        assert seg.gripper_source == "distances"
        tb = _true_boundaries(truth)
        assert _pause_holding(truth, truth.grasp_time)[0] <= seg.grasp_time <= tb[1]
        assert tb[3] <= seg.release_time <= _pause_holding(truth, truth.release_time)[1]


@pytest.mark.parametrize("seed", [0, 5, 9])
def test_pauses_recovers_stops(seed):
    demo, truth = generate_pick_and_place(seed=seed, stop_pauses=True, gripper_signal=False)
    seg = segment(demo, "pauses")
    assert seg.names == SEQUENCE and seg.gripper_source == "pauses"
    err = np.abs(np.array(seg.boundaries) - _true_boundaries(truth))
    assert err.max() <= TOL
    tb = _true_boundaries(truth)
    assert _pause_holding(truth, truth.grasp_time)[0] <= seg.grasp_time <= tb[1]
    assert tb[3] <= seg.release_time <= _pause_holding(truth, truth.release_time)[1]


def test_pauses_without_final_stop_gives_five_skills():
    demo, truth = generate_pick_and_place(seed=4, stop_pauses=True)
    release_end = truth.intervals[4][2]
    seg = segment(demo.slice_time(0.0, release_end + 0.3), "pauses")
    assert seg.names == SEQUENCE[:5]


def test_failed_first_approach_makes_no_false_transition():
    demo, truth = generate_pick_and_place(seed=2, failed_approach=True)
    seg = segment(demo, "auto")
    t_back = truth.events["failed_approach"]
    assert seg.intervals[0].name == "reach"
    assert seg.intervals[0].t_end > t_back[1]  # the failed approach belongs to the reach
    assert seg.events["device_near_workpiece"] > t_back[1]  # the *latest* entry counts


def test_no_grasp_falls_back_to_one_generic_skill_with_reason():
    demo, _ = generate_pick_and_place(seed=1, grasp=False)
    with pytest.warns(LfdiaWarning, match="workpiece never moves"):
        seg = segment(demo, "auto")
    assert seg.names == ("generic",) and "never moves" in seg.fallback_reason
    with pytest.warns(LfdiaWarning, match="expected 5 or 4"):
        assert segment(demo, "pauses").names == ("generic",)


def test_workpiece_not_placed_falls_back():
    demo, truth = generate_pick_and_place(seed=3)
    t_mid_move = 0.5 * (truth.intervals[2][1] + truth.intervals[2][2])
    with pytest.warns(LfdiaWarning, match="still moving at the end"):
        seg = segment(demo.slice_time(0.0, t_mid_move + 3.0), "auto")
    assert seg.names == ("generic",)


def test_thresholds_are_parameters():
    demo, _ = generate_pick_and_place(seed=2)
    tight = SegmentationSettings(workpiece_proximity_m=0.03)  # pre-grasp (~7 cm) now outside the sphere
    seg = segment(demo, "auto", tight)
    assert seg.names == SEQUENCE
    assert seg.events["device_near_workpiece"] > segment(demo, "auto").events["device_near_workpiece"]
    d = distances(demo)
    assert set(d) >= {"device_workpiece", "workpiece_initial", "workpiece_assembly", "device_assembly"}


# -- bad input -----------------------------------------------------------------------
def _device_only(demo):
    return Demonstration(demo.t, {"device": demo.device}, demo.gripper, "device only")


def test_auto_without_workpiece_columns_is_an_error():
    demo, _ = generate_pick_and_place(seed=2)
    with pytest.raises(SegmentationError, match="workpiece"):
        segment(_device_only(demo), "auto")


def test_nothing_moving_is_an_error():
    t = np.arange(300) / 100.0
    still = BodyTrajectory(np.tile([0.3, 0.0, 0.3], (300, 1)), np.tile([0.0, 1.0, 0.0, 0.0], (300, 1)))
    demo = Demonstration(t, {"device": still, "workpiece": still, "assembly_point": still})
    for method in ("auto", "pauses", "none"):
        with pytest.raises(DemonstrationError, match="no tracked body moves"):
            segment(demo, method)


def test_unknown_method_is_an_error():
    demo, _ = generate_pick_and_place(seed=2)
    with pytest.raises(SegmentationError, match="'kmeans'"):
        segment(demo, "kmeans")


def test_too_short_demonstration_is_an_error():
    demo, _ = generate_pick_and_place(seed=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises((DemonstrationError, SegmentationError), match="samples"):
            segment(demo.take(slice(0, 3)), "auto")


def test_pauses_warn_when_a_missed_stop_merges_release_and_final_reach():
    """At 3x speed some stops are too short; seed 17 loses the one before the
    final reach, and the merged 'release' must not pass silently."""
    import warnings as _w

    from lfdia_drake.common.errors import LfdiaWarning
    from lfdia_drake.mtm.segmentation import segment
    from lfdia_drake.demonstration.synthetic.generator import generate_pick_and_place

    demo, _ = generate_pick_and_place(seed=17, speed=3.0, stop_pauses=True)
    with _w.catch_warnings(record=True) as caught:
        _w.simplefilter("always")
        seg = segment(demo, method="pauses")
    assert [i.name for i in seg.intervals][-1] == "release"
    assert any(issubclass(w.category, LfdiaWarning) and "max_release_travel_m" in str(w.message) for w in caught)
    demo, _ = generate_pick_and_place(seed=17, speed=1.0, stop_pauses=True)
    with _w.catch_warnings(record=True) as caught:
        _w.simplefilter("always")
        seg = segment(demo, method="pauses")
    assert len(seg.intervals) == 6
    assert not any("max_release_travel_m" in str(w.message) for w in caught)
