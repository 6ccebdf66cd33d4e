"""Numerical differentiation: exact on polynomials, robust to noise."""

import numpy as np
import pytest

from lfdia_drake.cdmp.differentiation import derivatives
from lfdia_drake.common.errors import InputError


def test_savgol_exact_on_cubic():
    t = np.arange(0, 2, 0.01)
    y = (1 + 2 * t - 3 * t**2 + 0.5 * t**3)[:, None]
    dy, ddy = derivatives(t, y)
    np.testing.assert_allclose(dy[:, 0], 2 - 6 * t + 1.5 * t**2, atol=1e-9)
    np.testing.assert_allclose(ddy[:, 0], -6 + 3 * t, atol=1e-7)


@pytest.mark.parametrize("method", ["savgol", "spline"])
def test_noise_robust_accelerations(method):
    rng = np.random.default_rng(0)
    t = np.arange(0, 10, 0.01)
    y = np.sin(t)[:, None] * 0.2
    noisy = y + rng.normal(scale=1e-3, size=y.shape)  # 1 mm tracking noise
    _, ddy = derivatives(t, noisy, method=method)
    _, ddy_raw = derivatives(t, noisy, method="gradient")
    err = np.sqrt(np.mean((ddy[50:-50, 0] + 0.2 * np.sin(t[50:-50])) ** 2))
    err_raw = np.sqrt(np.mean((ddy_raw[50:-50, 0] + 0.2 * np.sin(t[50:-50])) ** 2))
    assert err < 0.05 * err_raw
    assert err < 0.3  # m/s^2


def test_spline_handles_non_uniform_samples_and_savgol_refuses():
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(0.005, 0.015, 500))
    y = np.sin(t)[:, None]
    dy, _ = derivatives(t, y, method="spline")
    np.testing.assert_allclose(dy[10:-10, 0], np.cos(t[10:-10]), atol=1e-3)
    with pytest.raises(InputError, match="uniform sampling"):
        derivatives(t, y)


def test_bad_inputs():
    with pytest.raises(InputError, match="at least 3"):
        derivatives([0, 1], [[0], [1]])
    with pytest.raises(InputError, match="strictly increasing"):
        derivatives([0, 1, 1], [[0], [1], [2]])
    with pytest.raises(InputError, match="samples"):
        derivatives([0, 1, 2], [[0], [1]])
