"""Imitation quality on a demonstration from another source than the project's
generator, side by side with movement_primitives' CartesianDMP (a test-only dependency)."""

import numpy as np
import pytest

from lfdia_drake.cdmp.single import FitSettings
from lfdia_drake.cdmp.model import CartesianDmp

from .handwritten_demo import handwritten_demo

mp_dmp = pytest.importorskip("movement_primitives.dmp")


def _rms(a, b):
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


@pytest.fixture(scope="module")
def demo():
    return handwritten_demo()


@pytest.mark.parametrize("n_basis", [10, 50, 200])
def test_default_single_cdmp_fit_imitates_at_least_as_well_as_movement_primitives(demo, n_basis):
    t, p, q = demo
    s = FitSettings(n_basis=n_basis)
    ours = CartesianDmp.fit(t, p, q, n_basis=n_basis, stiffness=s.stiffness, alpha_s=s.alpha_s,
                            weights_method=s.weights_method, differentiation=s.differentiation)
    err = _rms(ours.rollout(dt=0.01).positions[: len(t)], p)
    peer = mp_dmp.CartesianDMP(execution_time=t[-1], dt=0.01, n_weights_per_dim=n_basis, int_dt=0.001)
    peer.imitate(t, np.hstack([p, q]))
    err_peer = _rms(peer.open_loop()[1][: len(t), :3], p)
    assert err <= err_peer, (n_basis, err, err_peer)
    if n_basis == 200:
        assert err < 2e-3  # the high-N accuracy is kept


def test_lwr_is_what_loses_at_few_basis_functions(demo):
    # the thesis' LWR, everything else equal: several times worse at N = 10
    t, p, q = demo
    lwr = CartesianDmp.fit(t, p, q, n_basis=10, stiffness=100.0, weights_method="lwr")
    lsq = CartesianDmp.fit(t, p, q, n_basis=10, stiffness=100.0, weights_method="lstsq")
    e_lwr = _rms(lwr.rollout(dt=0.01).positions[: len(t)], p)
    e_lsq = _rms(lsq.rollout(dt=0.01).positions[: len(t)], p)
    assert e_lwr > 2.0 * e_lsq
