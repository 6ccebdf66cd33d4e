"""The start-pinned least-squares fit (CartesianDmp.fit(pin_start=True)): the forcing at
the start equals the target there, so the shipped final reach after release does not dip
back towards the part it released (issue 13)."""

import warnings

import numpy as np
import pytest

from lfdia_drake.cdmp.basis import RbfBasis, fit_weights_lstsq
from lfdia_drake.cdmp.model import CartesianDmp


def test_pinned_fit_meets_the_first_target_exactly_and_is_the_constrained_optimum():
    rng = np.random.default_rng(3)
    basis = RbfBasis(6)
    s = np.exp(-6.9 * np.linspace(0, 1, 300))
    f = rng.normal(size=(300, 2))
    w = fit_weights_lstsq(basis, s, f, pin_first=True)
    np.testing.assert_allclose(basis.features(s[:1]) @ w, f[:1], atol=1e-9)
    # any feasible perturbation (keeping the first value) does not lower the squared error
    phi = basis.features(s)
    a = basis.features(s[:1])[0]
    for _ in range(20):
        d = rng.normal(size=(6, 2))
        d -= np.outer(a, a @ d) / (a @ a)
        assert np.sum((phi @ (w + 1e-3 * d) - f) ** 2) >= np.sum((phi @ w - f) ** 2) - 1e-12


def test_final_reach_after_release_does_not_dip_towards_the_released_part_when_pinned():
    from lfdia_drake.data import example_path
    from lfdia_drake.demonstration.csv_format import read_demonstration

    from lfdia_drake.mtm.learning import learn_task

    demo = read_demonstration(example_path("pick_and_place.csv"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reach = learn_task(demo, segmentation="auto", phase_floor=False).skills[-1]  # Table B.5's N = sigma T
    assert reach.role == "reach_final" and reach.dmp.n_basis == 5
    t, dev = demo.t, demo.body("device")
    seg = (t >= reach.t_start_s) & (t <= reach.t_end_s)
    p_part = demo.body("workpiece").positions[np.flatnonzero(seg)[0]]  # the part just released
    depth = {}
    for pin in (False, True):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            d = CartesianDmp.fit(t[seg], dev.positions[seg], dev.quaternions[seg], n_basis=5, stiffness=100.0,
                                 weights_method="lstsq", pin_start=pin)
        r = d.rollout(dt=0.01)
        gap = np.linalg.norm(r.positions - p_part, axis=1)
        depth[pin] = gap[0] - gap.min()  # how far it comes back towards the part
    assert depth[True] < 1e-3 < depth[False]
