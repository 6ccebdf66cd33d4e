"""The single-CDMP fit settings and their defaults, apart from the fit itself so
that ``lfdia learn --help`` shows the defaults without importing NumPy or
SciPy (issue 24)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class FitSettings:
    """CDMP fit parameters: ``n_basis`` N, ``stiffness`` K (thesis Table 4.4: 100),
    ``alpha_s`` (6.9, Table B.5), ``weights_method`` and ``differentiation``.

    ``weights_method`` defaults to global least squares (as the task
    learner): the thesis' LWR fits each weight under its own kernel alone,
    which at few basis functions (narrow kernels, h = 1/(c_{n+1} - c_n)^2)
    leaves the forcing term between centres unfitted -- on a 19 s
    hand-written demonstration with pauses, 62 mm RMS at N = 10 against
    14 mm with least squares and 16 mm for movement_primitives' DMP
    (docs/benchmarks.md, issue 13)."""

    n_basis: int = 50
    stiffness: float = 100.0
    alpha_s: float = 6.9
    weights_method: str = "lstsq"
    differentiation: str = "savgol"
