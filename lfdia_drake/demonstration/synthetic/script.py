"""The worker's script: MTM-1 element sequence of a synthetic demonstration.

:func:`plan_device` appends the device motions and pauses of one
pick-and-place (or of an aimless wander without grasp) to a
:class:`~lfdia_drake.demonstration.synthetic.plan.Timeline` and returns the ground-truth
timing. Durations at speed 1 are chosen so the task takes about 30 s, the
pace of a worker demonstrating with a hand-held mock-up (slower than MTM-1's
standard times for a practised worker, Appendix C).
"""

from __future__ import annotations

import numpy as np

from lfdia_drake.common import rotations
from lfdia_drake.demonstration.synthetic.plan import compose, yaw_q

# Nominal durations at speed 1, s; each is varied by +-10 % per demonstration.
BASE_DURATIONS = {
    "reach": 4.5, "grasp": 2.5, "grasp_dwell": 0.8, "move": 7.5, "position": 3.5,
    "release_dwell": 0.6, "release": 2.0, "retreat": 5.0, "backoff": 1.8, "reapproach": 2.5,
}


def _tilt(rng, low_deg=2.0, high_deg=5.0):
    a = rng.uniform(0.0, 2.0 * np.pi)
    return np.deg2rad(rng.uniform(low_deg, high_deg)) * np.array([np.cos(a), np.sin(a), 0.0])


def _shifted(pose, dp, yaw=0.0):
    """Pose moved by world offset ``dp`` (m) and turned by ``yaw`` (rad) about world z."""
    return np.asarray(pose[0]) + np.asarray(dp, float), rotations.multiply(yaw_q(yaw), pose[1])


def _mid(span):
    return 0.5 * (span[0] + span[1])


def _reach(tl, rng, dur, pause, grasp, pre_grasp, params, events):
    """First reach, optionally with a failed approach; returns its start time.

    The failed approach comes to about 5 cm beside and 2 cm above the grasp pose, turned
    10 to 20 degrees, pauses, backs off up and away, pauses, and reaches again.
    """
    start = tl.t
    if params.failed_approach:
        a = rng.uniform(0.0, 2.0 * np.pi)
        side = np.array([np.cos(a), np.sin(a), 0.0])
        near = _shifted(grasp, 0.05 * side + [0.0, 0.0, 0.02], np.deg2rad(rng.uniform(10, 20)))
        tl.go(dur["reach"], near, lift=0.03, tilt=_tilt(rng))
        tl.hold(pause())
        tl.go(dur["backoff"], _shifted(near, 0.06 * side + [0.0, 0.0, 0.10]), tilt=_tilt(rng))
        tl.hold(pause())
        events["failed_approach"] = (start, tl.t)
        tl.go(dur["reapproach"], pre_grasp, lift=0.02)
    else:
        tl.go(dur["reach"], pre_grasp, lift=0.03, tilt=_tilt(rng))
    return start


def _pick_and_place(tl, rng, dur, pause, scene, params):
    wp_to_tcp = scene.extra["wp_to_tcp"]
    grasp = compose(scene.workpiece, wp_to_tcp)
    pre_grasp = _shifted(grasp, [*rng.uniform(-0.01, 0.01, 2), rng.uniform(0.06, 0.08)],
                         np.deg2rad(rng.uniform(-4, 4)))
    place = compose(scene.workpiece_final, wp_to_tcp)
    misalign = rng.uniform(0.003, 0.006) * rng.choice([-1.0, 1.0], 2)
    pre_place = _shifted(place, [*misalign, rng.uniform(0.018, 0.022)],
                         np.deg2rad(rng.uniform(3, 7) * rng.choice([-1.0, 1.0])))
    lifted = _shifted(place, [0.0, 0.0, rng.uniform(0.04, 0.06)])
    events, pauses = {}, []

    motion_start = _reach(tl, rng, dur, pause, grasp, pre_grasp, params, events)
    pauses.append(tl.hold(pause()))
    tl.go(dur["grasp"], grasp)
    pauses.append(tl.hold(pause() + dur["grasp_dwell"]))
    grasp_time = pauses[-1][0] + 0.35 * (pauses[-1][1] - pauses[-1][0])
    move_span = tl.go(dur["move"], pre_place, lift=rng.uniform(0.08, 0.12), tilt=_tilt(rng, 3, 6),
                      xy_window=(0.15, 1.0), rot_window=(0.1, 0.9))
    pauses.append(tl.hold(pause()))
    tl.go(dur["position"], place, xy_window=(0.0, 0.7), z_window=(0.2, 1.0), rot_window=(0.0, 0.7))
    pauses.append(tl.hold(pause() + dur["release_dwell"]))
    release_time = pauses[-1][0] + 0.65 * (pauses[-1][1] - pauses[-1][0])
    tl.go(dur["release"], lifted)
    pauses.append(tl.hold(pause()))
    tl.go(dur["retreat"], scene.end, lift=0.03, tilt=_tilt(rng))

    cuts = [motion_start] + [_mid(p) for p in pauses[-5:]] + [tl.t]
    names = ("reach", "grasp", "move", "position", "release", "reach")
    intervals = [(n, cuts[k], cuts[k + 1]) for k, n in enumerate(names)]
    return {
        "intervals": intervals, "grasp_time": grasp_time, "release_time": release_time,
        "pauses": _all_pauses(tl), "events": events, "motion_start": motion_start,
        "motion_end": tl.t, "move_span": move_span,
    }


def _wander(tl, rng, dur, pause, scene, params):
    """No grasp: hover over the workpiece, drift over the jig, go back."""
    motion_start = tl.t
    hover = _shifted(compose(scene.workpiece, scene.extra["wp_to_tcp"]), [0.0, 0.0, rng.uniform(0.10, 0.14)])
    over_jig = _shifted(compose(scene.workpiece_final, scene.extra["wp_to_tcp"]),
                        [*rng.uniform(-0.03, 0.03, 2), rng.uniform(0.12, 0.16)], rng.uniform(-0.3, 0.3))
    tl.go(dur["reach"], hover, lift=0.03, tilt=_tilt(rng))
    tl.hold(pause() + dur["grasp_dwell"])
    tl.go(dur["move"], over_jig, lift=0.04, tilt=_tilt(rng, 3, 6))
    tl.hold(pause() + dur["release_dwell"])
    tl.go(dur["retreat"], scene.end, lift=0.03, tilt=_tilt(rng))
    return {
        "intervals": [], "grasp_time": None, "release_time": None,
        "pauses": _all_pauses(tl), "events": {}, "motion_start": motion_start,
        "motion_end": tl.t, "move_span": None,
    }


def _all_pauses(tl):
    """Stationary spans between consecutive motions of the timeline."""
    phases = tl.phases
    return [(a[1], b[0]) for a, b in zip(phases, phases[1:]) if b[0] > a[1]]


def plan_device(tl, scene, rng, params) -> dict:
    """Append the demonstrator's motions to ``tl``; return timing ground truth.

    Returns
    -------
    dict
        ``intervals`` [(name, t0, t1)], ``grasp_time``, ``release_time``,
        ``pauses`` [(t0, t1)], ``events`` {name: (t0, t1)},
        ``motion_start``, ``motion_end``, ``move_span`` (t0, t1) or None.
    """
    dur = {k: v * rng.uniform(0.9, 1.1) / params.speed for k, v in BASE_DURATIONS.items()}
    lo, hi = params.pauses

    def pause():
        return rng.uniform(lo, hi)

    plan = _pick_and_place if params.grasp else _wander
    return plan(tl, rng, dur, pause, scene, params)
