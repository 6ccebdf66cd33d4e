"""Parameters of the thesis' Chapter 5 experiments (Tables B.3 and B.4).

One source of truth for both experiment modules, the CLI and the tests.
The scene geometry is in the scenario files ``models/scenarios/ch5_exp1.yaml``
and ``ch5_exp2.yaml``; the field gains, the CDMP parameters and the
demonstrations are here, because the scenario schema has no slot for them.

Table B.3/B.4 name the direction exponent of (5.19) "beta" in their header;
it is ``iota`` here (``beta`` is the surface scaling of 5.5).

Rotational gains (NOTES erratum 8). The thesis differentiates with respect
to (qx, qy, qz) of the end-effector quaternion, qw implied; we differentiate
with respect to the CDMP's rotational state e_q. Near q = identity (where
both experiments start and end) ``q_v ~ theta / 2``, so the thesis'
rotational gradient is twice ours and its ``lam_q`` corresponds to
``ROTATIONAL_GAIN_FACTOR * lam_q`` here. The experiments report results
with the thesis' values and with the rescaled ones, plus the ratio measured
along the reproduced paths (:func:`lfdia_drake.experiments.ch5_common.gain_ratio`).
"""

from __future__ import annotations

import numpy as np

#: lam_q(ours) = factor * lam_q(thesis), exact at q = identity (see above).
ROTATIONAL_GAIN_FACTOR = 2.0

#: Sample time of the generated demonstrations and of the thesis' Euler steps, s.
DT = 0.01


def _gains(lam_x, lam_q, iota, eta):
    return {"lam": [lam_x] * 3 + [lam_q] * 3, "iota": iota, "eta": eta}


# --- Table B.3: experiment 1 -------------------------------------------------
EXP1 = {
    "scenario": "ch5_exp1",
    "cdmp": {"alpha_s": 7.0, "stiffness": 600.0, "n_basis": 40},
    # The thesis gives no duration or speed profile for the straight
    # demonstration; our choice: 10 s, minimum-jerk along x.
    "demonstration": {"duration_s": 10.0, "p_start": [0.0, 0.0, 0.0], "p_goal": [1.0, 0.0, 0.0],
                      "q": [1.0, 0.0, 0.0, 0.0], "profile": "minimum jerk along x"},
    "rollout_duration_s": 15.0,
    "settings": {
        "translational": {"obstacle": _gains(1.0, 0.0, 2.0, 2.0)},
        "rotational": {"obstacle": _gains(0.0, 20.0, 2.0, 2.0)},
        "both": {"obstacle": _gains(2.0, 60.0, 2.0, 2.0)},
    },
}

# --- Table B.4: experiment 2 -------------------------------------------------
EXP2 = {
    "scenario": "ch5_exp2",
    "cdmp": {"alpha_s": 7.0, "stiffness": 500.0, "n_basis": 80},
    "demonstration": {"duration_s": 20.0, "x": "0.2 + t / T (m)", "z": "0.2 + exp(-0.1 (t - T/2)^2) (m)",
                      "q": [1.0, 0.0, 0.0, 0.0]},
    "p_goal": [1.2, 0.0, 0.2],
    "rollout_duration_s": 50.0,
    "tolerance_m": 1e-3,
    "gains": {
        "obstacle_1": _gains(50.0, 3000.0, 1.0, 1.0),
        "obstacle_2": _gains(20.0, 700.0, 1.0, 2.0),
        "obstacle_3": _gains(10.0, 200.0, 2.0, 2.0),
        "workspace": _gains(5.0, 1.0, 1.0, 1.0),
        "goal": {"kappa": [10.0] * 6, "c0": 0.1},
    },
    "thesis": {"time_to_1mm_with_goal_s": 25.08, "time_to_1mm_without_goal_s": 36.48},
}


#: The thesis' forcing-term fit (NOTES erratum 11): global least squares on
#: backward-difference derivatives, no rest padding, no start constraint.
THESIS_FIT = {"weights_method": "lstsq", "differentiation": "backward", "rest_padding": 0.0, "pin_start": False}
#: The project's default fit (:meth:`lfdia_drake.cdmp.CartesianDmp.fit`).
DEFAULT_FIT = {"weights_method": "lwr", "differentiation": "savgol", "rest_padding": 0.1}

#: Experiment 2's configurations. "thesis" reproduces the figures of Section
#: 5.5 (NOTES errata 9, 11); each other one changes one or two choices.
EXP2_VARIANTS = {
    "thesis": {"goal_attraction": "acceleration", "fit": THESIS_FIT, "method": "euler", "gains": "thesis",
               "why": "what produced the thesis' figures: attraction at acceleration level, fit without padding"},
    "eq_5_26": {"goal_attraction": "velocity", "fit": THESIS_FIT, "method": "euler", "gains": "thesis",
                "why": "eq. (5.26) as printed: attraction at velocity level, the thesis' fit"},
    "project_defaults": {"goal_attraction": "velocity", "fit": DEFAULT_FIT, "method": "euler", "gains": "thesis",
                         "why": "the project's defaults: eq. (5.26), LWR on Savitzky-Golay derivatives, rest padding"},
    "rk4": {"goal_attraction": "acceleration", "fit": THESIS_FIT, "method": "rk4", "gains": "thesis",
            "why": "as 'thesis', integrated with RK4 instead of explicit Euler"},
    "rescaled_gains": {"goal_attraction": "acceleration", "fit": THESIS_FIT, "method": "euler", "gains": "rescaled",
                       "why": "as 'thesis', rotational gains rescaled for the e_q gradient (NOTES erratum 8)"},
}


def rescaled(gains: dict, factor: float = ROTATIONAL_GAIN_FACTOR) -> dict:
    """Copy of a gains mapping with every rotational ``lam`` (and ``kappa``) times ``factor``."""
    out = {}
    for name, g in gains.items():
        g = dict(g)
        for key in ("lam", "kappa"):
            if key in g:
                v = list(g[key])
                g[key] = v[:3] + [factor * x for x in v[3:]]
        out[name] = g
    return out


def exp1_demonstration(dt: float = DT):
    """Straight minimum-jerk demonstration: ``(t (n,), p (n, 3), q (n, 4))``."""
    d = EXP1["demonstration"]
    T = d["duration_s"]
    t = dt * np.arange(int(round(T / dt)) + 1)
    s = t / T
    h = 10 * s**3 - 15 * s**4 + 6 * s**5
    p0, p1 = np.asarray(d["p_start"]), np.asarray(d["p_goal"])
    return t, p0 + h[:, None] * (p1 - p0), np.tile(d["q"], (len(t), 1))


def exp2_demonstration(dt: float = DT):
    """Table B.4's demonstration: ``x = 0.2 + t/T``, ``z = 0.2 + exp(-0.1 (t - T/2)^2)``."""
    T = EXP2["demonstration"]["duration_s"]
    t = dt * np.arange(int(round(T / dt)) + 1)
    p = np.stack([0.2 + t / T, np.zeros_like(t), 0.2 + np.exp(-0.1 * (t - T / 2) ** 2)], axis=1)
    return t, p, np.tile(EXP2["demonstration"]["q"], (len(t), 1))
