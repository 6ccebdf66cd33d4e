"""Canonical system (thesis eq. 3.2) and RBF forcing term (3.3, 3.4) of a DMP.

The phase ``s`` decays from 1 as ``tau * ds/dt = -alpha_s * s``; with the
default ``alpha_s = 6.9 = -ln(0.001)`` it reaches 0.001 at ``t = tau``
(NOTES erratum 6). The forcing term is a normalised mixture of ``N``
Gaussian radial basis functions in ``s``, multiplied by ``s`` so it vanishes
as the phase ends.
"""

from __future__ import annotations

import numpy as np

from lfdia_drake.common.errors import InputError
from lfdia_drake.common.values import check_positive  # noqa: F401  (used here and by the systems)

ALPHA_S_DEFAULT = 6.9
#: Most basis functions per dimension a fit uses. Beyond this the forcing
#: term resolves faster than a person moves (2,000 RBFs over even a 10 min
#: skill are one per 0.3 s); learners cap sigma * T here and say so.
MAX_BASIS = 2000
#: Samples processed at once by the fits, so memory stays bounded for long
#: demonstrations (an hour at 100 Hz and more).
FIT_CHUNK_SAMPLES = 50_000


def phase(t, *, tau: float, alpha_s: float = ALPHA_S_DEFAULT) -> np.ndarray:
    """Closed-form phase ``s(t) = exp(-alpha_s t / tau)`` (eq. 3.2), t in s."""
    return np.exp(-alpha_s * np.asarray(t, dtype=float) / tau)


def euler_phase(n_steps: int, *, dt: float, tau: float, alpha_s: float = ALPHA_S_DEFAULT) -> np.ndarray:
    """Phase of eq. 3.2 integrated with explicit Euler at step ``dt``: (n_steps+1,)."""
    factor = 1.0 - alpha_s * dt / tau
    return factor ** np.arange(n_steps + 1, dtype=float)


def rbf_centers(n_basis: int, *, alpha_s: float = ALPHA_S_DEFAULT) -> np.ndarray:
    """Centres ``c_n = exp(-alpha_s (n-1)/(N-1))``, equally spaced in time (3.4)."""
    if n_basis == 1:
        return np.array([1.0])
    return np.exp(-alpha_s * np.arange(n_basis) / (n_basis - 1.0))


def rbf_widths(centers: np.ndarray) -> np.ndarray:
    """Widths ``h_n = 1/(c_{n+1} - c_n)^2`` and ``h_N = h_{N-1}`` (3.4)."""
    if len(centers) == 1:
        return np.array([1.0])
    h = 1.0 / np.diff(centers) ** 2
    return np.append(h, h[-1])


class RbfBasis:
    """Normalised RBFs times phase: ``Phi(s)[n] = psi_n(s) s / sum_m psi_m(s)``.

    Only the ``2 * WINDOW + 1`` basis functions whose centres are nearest to
    a phase value are evaluated for it; the others are below ``exp(-45)`` of
    the nearest one for every N (the centres' spacing grows geometrically,
    so ``h_n (s - c_n)^2 > 45`` outside the window), which is below double
    precision once normalised. The normalisation is done relative to the
    largest activation, so phases beyond the last centre (a rollout longer
    than tau) keep the last basis' weight instead of underflowing to 0/0.

    Parameters
    ----------
    n_basis : int
        Number of basis functions N >= 1.
    alpha_s : float
        Canonical-system decay rate; fixes the centres.
    """

    WINDOW = 20

    def __init__(self, n_basis: int, *, alpha_s: float = ALPHA_S_DEFAULT):
        if isinstance(n_basis, bool) or not isinstance(n_basis, (int, np.integer)) or n_basis < 1:
            raise InputError(f"n_basis must be an integer >= 1; got {n_basis!r}")
        self.n_basis = int(n_basis)
        self.alpha_s = check_positive(alpha_s, name="alpha_s")
        self.centers = rbf_centers(self.n_basis, alpha_s=self.alpha_s)
        self.widths = rbf_widths(self.centers)
        self._ascending = self.centers[::-1].copy()

    def _window(self, s):
        """Indices (m, k) of the basis functions near each phase and their
        exponents ``-h (s - c)^2`` (m, k)."""
        n, k = self.n_basis, min(self.n_basis, 2 * self.WINDOW + 1)
        nearest = n - 1 - np.clip(np.searchsorted(self._ascending, s), 0, n - 1)
        lo = np.clip(nearest - self.WINDOW, 0, n - k)
        idx = lo[:, None] + np.arange(k)
        return idx, -self.widths[idx] * (s[:, None] - self.centers[idx]) ** 2

    def _normalised(self, s):
        s = np.atleast_1d(np.asarray(s, dtype=float))
        idx, a = self._window(s)
        e = np.exp(a - a.max(axis=1, keepdims=True))
        return idx, e * (s / e.sum(axis=1))[:, None]

    def features(self, s) -> np.ndarray:
        """Features ``psi_n(s) s / sum psi(s)``, dense (m, N); ``f = features @ w``."""
        idx, phi = self._normalised(s)
        out = np.zeros((len(phi), self.n_basis))
        np.put_along_axis(out, idx, phi, axis=1)
        return out

    def evaluate(self, s, weights) -> np.ndarray:
        """Forcing ``f(s) = features(s) @ weights``, (m, d), without the dense matrix."""
        if self.n_basis <= 2 * self.WINDOW + 1:
            # every basis function is in every window: the same sums without the index
            # search and gather (a discrete CDMP evaluates 3 phases per control step)
            s = np.atleast_1d(np.asarray(s, dtype=float))
            a = s[:, None] - self.centers
            a *= a
            a *= -self.widths
            a -= a.max(axis=1, keepdims=True)
            e = np.exp(a, out=a)
            e *= (s / e.sum(axis=1))[:, None]
            return e @ weights
        idx, phi = self._normalised(s)
        return np.einsum("mk,mkd->md", phi, weights[idx])

    def lwr_sums(self, s, values):
        """``sum_i psi_n(s_i) s_i values_i`` (N, d) and ``sum_i psi_n(s_i) s_i^2`` (N,)
        over the window of each sample (the kernel sums of LWR)."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        values = np.asarray(values, dtype=float)
        num, den = np.zeros((self.n_basis, values.shape[1])), np.zeros(self.n_basis)
        for a in range(0, len(s), FIT_CHUNK_SAMPLES):  # bounded memory on long demonstrations
            sc, vc = s[a:a + FIT_CHUNK_SAMPLES], values[a:a + FIT_CHUNK_SAMPLES]
            idx, expo = self._window(sc)
            psi = np.exp(expo)
            flat = idx.ravel()
            den += np.bincount(flat, weights=(psi * (sc * sc)[:, None]).ravel(), minlength=self.n_basis)
            ps = (psi * sc[:, None]).ravel()
            for d in range(values.shape[1]):
                num[:, d] += np.bincount(flat, weights=ps * np.repeat(vc[:, d], idx.shape[1]), minlength=self.n_basis)
        return num, den


def fit_weights_lwr(basis: RbfBasis, s: np.ndarray, f_target: np.ndarray) -> np.ndarray:
    """Locally weighted regression, one weight per basis and dimension.

    ``w_n = sum_i psi_n(s_i) s_i f_i / sum_i psi_n(s_i) s_i^2`` — the
    weighted least-squares fit of ``f ~ w_n s`` under kernel ``psi_n``.
    ``s`` (m,), ``f_target`` (m, d); returns (N, d).
    """
    num, den = basis.lwr_sums(s, f_target)
    return num / np.maximum(den, 1e-300)[:, None]


def fit_weights_lstsq(basis: RbfBasis, s: np.ndarray, f_target: np.ndarray, *, ridge: float = 1e-10,
                      pin_first: bool = False) -> np.ndarray:
    """Global (ridge-regularised) least squares of ``features(s) @ w = f``; (N, d).

    ``pin_first``: fit the first sample exactly (an equality constraint,
    solved with its Lagrange multiplier): the forcing at the start phase
    then equals the target there, so the DMP starts with the demonstrated
    acceleration instead of the least-squares compromise of the first basis
    function (which, at few basis functions, carries mid-motion forcing
    into the start: the 13 mm dip of the shipped final reach, issue 13).

    Each sample has at most ``2 * WINDOW + 1`` non-zero features, so the
    normal equations are accumulated as sparse products over chunks of
    samples: memory ``O(N^2 + chunk)`` and time ``O(m * WINDOW^2)``
    whatever the demonstration's length.
    """
    from scipy.sparse import csr_matrix

    s = np.atleast_1d(np.asarray(s, dtype=float))
    f_target = np.asarray(f_target, dtype=float)
    n = basis.n_basis
    gram, rhs = np.zeros((n, n)), np.zeros((n, f_target.shape[1]))
    for a in range(0, len(s), FIT_CHUNK_SAMPLES):
        idx, phi = basis._normalised(s[a:a + FIT_CHUNK_SAMPLES])
        k = idx.shape[1]
        P = csr_matrix((phi.ravel(), idx.ravel(), np.arange(0, phi.size + 1, k)), shape=(len(phi), n))
        gram += (P.T @ P).toarray()
        rhs += P.T @ f_target[a:a + FIT_CHUNK_SAMPLES]
    gram[np.diag_indices_from(gram)] += ridge * max(np.trace(gram) / len(gram), 1e-300)
    if not pin_first:
        return np.linalg.solve(gram, rhs)
    a = basis.features(s[:1])  # (1, N)
    kkt = np.block([[gram, a.T], [a, np.zeros((1, 1))]])
    return np.linalg.solve(kkt, np.vstack([rhs, f_target[:1]]))[:n]
