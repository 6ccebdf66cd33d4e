"""The compiled exact distance against the reference implementation and dense surface sampling.

1,000 random pairs from round to box-like (eps 0.1 to 2), separated and
overlapping; containment pairs likewise. The reference is about 50x slower
than the compiled code: it is compared on the first 300 of the signed-distance
pairs and 100 of the containment pairs (both cases exercised in each). Tolerances:
1e-7 m between the two implementations (both converge to 1e-9 m gaps where
separated), the sampling resolution against dense surface samples.
"""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from lfdia_drake.common import rotations as rot
from lfdia_drake.common.errors import InputError
from lfdia_drake.fields.superquadric import Superquadric
from lfdia_drake.fields.exact_distance import containment_clearance, fibonacci_sphere, signed_distance

N_PAIRS = 1000
#: pairs compared against the reference implementation (25 ms a pair on this machine)
N_REFERENCE = 300


def _shape(rng, scale=1.0, spread=0.3):
    return Superquadric.make(rng.uniform(0.05, 0.3, 3) * scale, rng.uniform(0.1, 2.0, 2),
                             rng.normal(size=3) * spread, rot.normalize(rng.normal(size=4)))


def _pairs(seed, n):
    rng = np.random.default_rng(seed)
    return [(_shape(rng), _shape(rng)) for _ in range(n)]


def _dense(shape, n=90):
    """Surface samples: the (eta, omega) grid (dense at edges and corners) plus the
    radial projection of uniform directions (dense on the flat faces of box-like shapes)."""
    grid = shape.surface_points(n, 2 * n).reshape(-1, 3)
    u = fibonacci_sphere(3 * n * n)
    radial = shape.p_WS + (u * shape.radius_along(u)[:, None])
    return np.vstack([grid, radial])


@pytest.fixture(scope="module")
def sd_results():
    pairs = _pairs(1, N_PAIRS)
    fast = [signed_distance(A, B) for A, B in pairs]
    return pairs, fast


def test_fast_signed_distance_is_finite_on_1000_pairs_and_equals_the_reference_on_300(sd_results):
    pairs, fast = sd_results
    for f in fast:
        assert np.isfinite(f.distance) and np.all(np.isfinite(f.normal))
        assert f.distance <= 0.0 or 0.0 <= f.gap <= 1e-8
    assert 0.3 * N_PAIRS < sum(f.distance > 0 for f in fast) < 0.95 * N_PAIRS  # both cases are exercised
    n_sep = 0
    for (A, B), f in zip(pairs[:N_REFERENCE], fast):
        r = signed_distance(A, B, backend="reference")
        if r.distance > 0 or f.distance > 0:
            n_sep += 1
            assert f.distance == pytest.approx(r.distance, abs=1e-7)
            assert 0.0 <= f.gap <= 1e-8
        else:
            # both maximise the same dual bound: the fast one is at least as good
            assert r.distance - 1e-7 <= f.distance <= 0.0
            assert f.distance == pytest.approx(r.distance, abs=1e-6)
    assert 0.3 * N_REFERENCE < n_sep < 0.95 * N_REFERENCE  # both cases are compared


def test_separated_distance_is_certified_by_dense_surface_sampling(sd_results):
    pairs, fast = sd_results
    checked = 0
    for (A, B), f in zip(pairs, fast):
        if f.distance <= 0 or checked >= 40:
            continue
        checked += 1
        sampled = cKDTree(_dense(B, 60)).query(_dense(A, 60))[0].min()
        assert sampled >= f.distance - 1e-9  # no sampled pair is closer than the certified bound
        assert sampled - f.distance < 0.01  # and the samples come close to it (grid resolution)
        # the witness points lie on the surfaces, at the upper-bound distance
        assert A.gauge(f.point_A) == pytest.approx(1.0, abs=1e-6)
        assert B.gauge(f.point_B) == pytest.approx(1.0, abs=1e-6)
        assert np.linalg.norm(f.point_B - f.point_A) == pytest.approx(f.upper_bound, abs=1e-12)


def test_penetration_depth_translating_along_the_normal_just_separates(sd_results):
    pairs, fast = sd_results
    checked = 0
    for (A, B), f in zip(pairs, fast):
        if f.distance >= -1e-3 or checked >= 150:
            continue
        checked += 1
        for delta in (1e-3, -1e-3):
            moved = B.moved(p_WS=B.p_WS + (-f.distance + delta) * f.normal)
            d = signed_distance(A, moved).distance
            # delta beyond the depth separates by delta; delta short of it still overlaps
            assert d == pytest.approx(delta, abs=2e-6) if delta > 0 else d < 0.0
    assert checked > 50


def test_fast_containment_equals_the_reference_and_dense_sampling():
    rng = np.random.default_rng(2)
    for i in range(N_PAIRS):
        K = _shape(rng, scale=0.5, spread=0.1)
        W = Superquadric.make(rng.uniform(0.4, 0.8, 3), rng.uniform(0.1, 2.0, 2), rng.normal(size=3) * 0.05,
                              rot.normalize(rng.normal(size=4)))
        c, n = containment_clearance(K, W)
        assert np.isfinite(c) and np.linalg.norm(n) == pytest.approx(1.0)
        if i < 100:  # the reference is 50x slower: a subset
            c_ref, _ = containment_clearance(K, W, backend="reference")
            assert c <= c_ref + 1e-7  # the same minimisation, at least as good
            assert c == pytest.approx(c_ref, abs=1e-6)
        if i % 5 == 0:
            # dense surface sampling: K moved along the worst normal by the clearance
            # plus 2 mm sticks out of W, by the clearance minus 2 mm it is inside
            out_ = W.gauge(_dense(K.moved(p_WS=K.p_WS + (c + 2e-3) * n), 60)).max()
            in_ = W.gauge(_dense(K.moved(p_WS=K.p_WS + (c - 2e-3) * n), 60)).max()
            assert out_ > 1.0 > in_


def test_backend_is_checked():
    A = Superquadric.make([0.1] * 3, [1, 1])
    with pytest.raises(InputError, match="backend"):
        signed_distance(A, A.moved(p_WS=[1, 0, 0]), backend="cuda")
