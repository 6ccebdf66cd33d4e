"""The pruned sphere search against the exhaustive one, and its bounds under truncation.

The pruned search (48 directions and the shapes' face normals, local
searches from the 5 best distinct basins) must find the same maximum as
the previous kernel's exhaustive search (local searches from the 4 best
of 400 directions) on seeded random pairs from round to box-like (eps 0.1
to 2); and a search cut short must still return a certified bound.
"""

import numpy as np
import pytest

from lfdia_drake.common import rotations as rot
from lfdia_drake.fields import exact_distance_fast as F
from lfdia_drake.fields import sphere_search as S
from lfdia_drake.fields.exact_distance import FAST_SCAN, FAST_STARTS, fibonacci_sphere, signed_distance
from lfdia_drake.fields.superquadric import Superquadric

N_PAIRS = 1000


def _shape(rng, scale=1.0, spread=0.3):
    return Superquadric.make(rng.uniform(0.05, 0.3, 3) * scale, rng.uniform(0.1, 2.0, 2),
                             rng.normal(size=3) * spread, rot.normalize(rng.normal(size=4)))


def _pairs(mode, seed, n):
    """n overlapping pairs (mode 0) or n shapes K inside-ish a larger W (mode 1), packed, with centre lines."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        if mode == 0:
            A, B = _shape(rng, spread=0.12), _shape(rng, spread=0.12)
            out.append((F.pack(A), F.pack(B), B.p_WS - A.p_WS))
        else:
            K = _shape(rng, 0.5, 0.1)
            W = Superquadric.make(rng.uniform(0.4, 0.8, 3), rng.uniform(0.1, 2.0, 2), rng.normal(size=3) * 0.05,
                                  rot.normalize(rng.normal(size=4)))
            out.append((F.pack(K), F.pack(W), K.p_WS - W.p_WS))
    return out


@pytest.mark.parametrize("mode", [0, 1], ids=["overlap", "containment"])
def test_pruned_search_finds_the_exhaustive_searchs_maximum(mode):
    scan, z = F.fibonacci_cached(FAST_SCAN), np.zeros(3)
    o_full, o_fast = np.empty(12), np.empty(12)
    worse, better, n = 0, 0, 0
    for A, B, c in _pairs(mode, 20 + mode, 3 * N_PAIRS if mode == 0 else N_PAIRS):
        if mode == 0 and F.gjk(A, B, c / np.linalg.norm(c), 1e-9, 200, o_full):
            continue  # separated: GJK's business
        n += 1
        S.maximise(mode, A, B, F.start_directions(c, 400, None), 4, o_full)
        f = S.search(mode, A, B, c, z, False, scan, FAST_STARTS, S.NEAR, o_fast)
        assert f == o_fast[0] and 1 <= o_fast[11] <= FAST_STARTS
        assert np.linalg.norm(o_fast[2:5]) == pytest.approx(1.0, abs=1e-12)
        worse += o_full[0] - f > 1e-7
        better += f - o_full[0] > 1e-7
        if n == N_PAIRS:
            break
    assert n == N_PAIRS
    # the same maximum on all but a few pairs in a thousand (measured on other seeds: 7 in
    # 12,433 overlapping, 9 in 6,000 containment pairs), where the exhaustive search misses
    # basins about as often
    assert worse <= 3, (worse, better)


def test_a_search_cut_short_is_still_a_certified_lower_bound():
    """Any direction's dual value bounds the signed distance from below: moving B
    along the returned normal by minus the value plus 1 mm separates the shapes,
    checked by GJK and by dense surface sampling, however poor the search."""
    rng = np.random.default_rng(4)
    tiny_scan, z, out = fibonacci_sphere(6), np.zeros(3), np.empty(12)
    checked = 0
    while checked < 30:
        A, B = _shape(rng), _shape(rng)
        c = B.p_WS - A.p_WS
        if signed_distance(A, B).distance >= 0.0:
            continue
        checked += 1
        f = S.search(0, F.pack(A), F.pack(B), c, z, False, tiny_scan, 1, S.NEAR, out)
        best = signed_distance(A, B).distance
        assert f <= best + 1e-12  # the full search is at least as good
        moved = B.moved(p_WS=B.p_WS + (-f + 1e-3) * out[2:5])
        assert signed_distance(A, moved).distance > 0.0
        u = fibonacci_sphere(4000)
        surf_A = A.p_WS + u * A.radius_along(u)[:, None]
        surf_B = moved.p_WS + u * moved.radius_along(u)[:, None]
        assert moved.gauge(surf_A).min() > 1.0 and A.gauge(surf_B).min() > 1.0
