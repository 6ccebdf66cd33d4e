"""MTM-1 skills and their CDMP parameters: the one source of Tables 4.4 and B.5.

Skills (thesis Section 4.3.1): ``reach``, ``grasp``, ``move``,
``position``, ``release`` and, when the expected sequence is not found, one
``generic`` skill parameterised as moving (Section 6.3). A pick-and-place
is ``reach, grasp, move, position, release`` plus a final ``reach`` away
from the assembly. Parameters are looked up by *role*: the skill name,
except that the final reach has role ``reach_final`` (Table B.5 gives it
its own stiffness).

Two parameter sets:

:data:`TABLE_B5` (default; LfD-IA framework, Appendix B.5 with NOTES
errata 5 and 6)
    stiffness K (70 or 500), alpha_s = 6.9 (s(tau) = 0.001), number of
    RBFs ``N = sigma * T_dem`` with the accuracy mode's ``sigma`` in 1/s
    (low / moderate / high: 1 / 5 / 10 for grasp, position, release; 1 for
    reach and move), raised by the task learner to at least
    :func:`phase_basis_floor` (22 at alpha_s = 6.9; see there why), and the
    reproduction modes of Section 6.4: testing =
    4x slower than demonstrated, collaborative = peak TCP speed 0.25 m/s
    (reach, move) or 0.10 m/s (grasp, position, release), industrial = as
    demonstrated.
:data:`TABLE_4_4` (the experiment of Section 4.4)
    K = 100 for all skills, alpha_s = 6.9, fixed ``N`` (10 for reach and
    move, 200 for grasp, position, release), ``tau_rep = tau_dem / 2`` for
    reach and move and ``tau_dem`` otherwise, start offset +3 cm per axis.
    The final reach, not in Table 4.4, takes the reach column.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from lfdia_drake.cdmp.basis import ALPHA_S_DEFAULT, check_positive
from lfdia_drake.common.errors import InputError
from lfdia_drake.common.skill_names import GENERIC, ROLES, SKILLS  # noqa: F401  (the one vocabulary)
ACCURACY_MODES = ("low", "moderate", "high")
REPRODUCTION_MODES = ("testing", "collaborative", "industrial")
ALPHA_S = ALPHA_S_DEFAULT  # 6.9 = -ln(0.001), NOTES erratum 6
TESTING_SLOWDOWN = 4.0  # testing mode: tau_rep = 4 tau_dem (Section 6.4, NOTES erratum 5)
MIN_BASIS = 2  # N = sigma * T_dem is rounded, and at least this


@dataclass(frozen=True)
class SkillParameters:
    """CDMP parameters of one skill role.

    Attributes
    ----------
    stiffness : float
        K of every dimension, 1/s^2 (tau-scaled time).
    alpha_s : float
        Canonical decay.
    sigma_per_s : dict or None
        ``{accuracy mode: RBFs per second of demonstration}``; or None with
        ``n_basis`` fixed.
    n_basis : int or None
        Fixed number of RBFs (Table 4.4).
    speed_cap_m_s : float
        Peak TCP speed in collaborative mode, m/s.
    tau_factor : float
        ``tau_rep / tau_dem`` of the parameter set's own reproduction
        (Table 4.4); 1 in Table B.5 (industrial mode is the demonstrated speed).
    """

    stiffness: float
    speed_cap_m_s: float
    alpha_s: float = ALPHA_S
    sigma_per_s: dict | None = None
    n_basis: int | None = None
    tau_factor: float = 1.0

    def basis_count(self, duration_s: float, accuracy: str, *, phase_floor: bool = False) -> int:
        """Number of RBFs N for a skill demonstrated over ``duration_s`` (s).

        A fixed ``n_basis`` is returned as it is; otherwise ``sigma * T``
        (the table's rule), and with ``phase_floor`` at least
        :func:`phase_basis_floor` of the role's ``alpha_s``.
        """
        if self.n_basis is not None:
            return int(self.n_basis)
        if accuracy not in ACCURACY_MODES:
            raise InputError(f"accuracy must be one of {ACCURACY_MODES}; got {accuracy!r}")
        n = max(MIN_BASIS, int(round(self.sigma_per_s[accuracy] * float(duration_s))))
        return max(n, phase_basis_floor(self.alpha_s)) if phase_floor else n


def phase_basis_floor(alpha_s: float = ALPHA_S) -> int:
    """Fewest RBFs that can follow a skill's start: ``N_min = ceil(3 alpha_s) + 1``.

    The goal-scaling term ``K y0 s`` of eq. 3.5 decays with the time constant
    ``tau / alpha_s`` (0.66 s for a 4.5 s skill at alpha_s = 6.9), and while the
    demonstration is still at rest the forcing term must cancel it, rising
    from 0 to about ``0.8 y0`` in that time. The centres are equally spaced in
    time, ``T / (N - 1)`` apart; this floor spaces them at most a third of
    that time constant apart (``N - 1 >= 3 alpha_s``), whatever the duration.
    With ``N = sigma T = 5`` (Table B.5's 1/s for a 4.5 s reach) they are
    1.1 s apart and the least-squares compromise lets the first basis
    function carry mid-motion forcing into the start: the shipped final reach
    after release came 13 mm back towards the part it had released, with a
    0.22 m/s speed spike (0.13 m/s demonstrated), and deviated 40 mm from the
    demonstration (issue 13). Measured on that reach and on hand-written
    pick-and-places (tests/handwritten_demo.py): at half the time constant
    (N = 15) the reach still comes back 0.4 to 1.0 mm, at a third (N = 22)
    0.02 to 0.2 mm, below the demonstrations' tracking noise.
    """
    return int(math.ceil(3.0 * check_positive(alpha_s, name="alpha_s"))) + 1


@dataclass(frozen=True)
class ParameterSet:
    """Parameters of all roles, with a name; ``start_offset_m`` (3,) is added to
    the first reach's start in the set's own experiment (Table 4.4), m."""

    name: str
    roles: dict
    start_offset_m: tuple = (0.0, 0.0, 0.0)
    notes: str = ""

    def __getitem__(self, role: str) -> SkillParameters:
        try:
            return self.roles[role]
        except KeyError:
            raise InputError(f"parameter set '{self.name}' has no role {role!r} (roles: {', '.join(self.roles)})") \
                from None


_FINE = {"low": 1.0, "moderate": 5.0, "high": 10.0}
_COARSE = {"low": 1.0, "moderate": 1.0, "high": 1.0}

TABLE_B5 = ParameterSet(
    "table-b5",
    {
        "reach": SkillParameters(70.0, 0.25, sigma_per_s=_COARSE),
        "grasp": SkillParameters(70.0, 0.10, sigma_per_s=_FINE),
        "move": SkillParameters(500.0, 0.25, sigma_per_s=_COARSE),
        "position": SkillParameters(500.0, 0.10, sigma_per_s=_FINE),
        "release": SkillParameters(70.0, 0.10, sigma_per_s=_FINE),
        "reach_final": SkillParameters(500.0, 0.25, sigma_per_s=_COARSE),
        GENERIC: SkillParameters(500.0, 0.25, sigma_per_s=_COARSE),
    },
    notes="Appendix B.5; reproduction-mode labels per NOTES erratum 5; alpha_s per erratum 6",
)

TABLE_4_4 = ParameterSet(
    "table-4.4",
    {
        "reach": SkillParameters(100.0, 0.25, n_basis=10, tau_factor=0.5),
        "grasp": SkillParameters(100.0, 0.10, n_basis=200),
        "move": SkillParameters(100.0, 0.25, n_basis=10, tau_factor=0.5),
        "position": SkillParameters(100.0, 0.10, n_basis=200),
        "release": SkillParameters(100.0, 0.10, n_basis=200),
        "reach_final": SkillParameters(100.0, 0.25, n_basis=10, tau_factor=0.5),
        GENERIC: SkillParameters(100.0, 0.25, n_basis=10),
    },
    start_offset_m=(0.03, 0.03, 0.03),
    notes="Table 4.4; alpha_s per NOTES erratum 6; the final reach takes the reach column",
)

PARAMETER_SETS = {TABLE_B5.name: TABLE_B5, TABLE_4_4.name: TABLE_4_4}


def parameter_set(name_or_set) -> ParameterSet:
    """A :class:`ParameterSet` by name (``"table-b5"``, ``"table-4.4"``) or as given."""
    if isinstance(name_or_set, ParameterSet):
        return name_or_set
    try:
        return PARAMETER_SETS[name_or_set]
    except KeyError:
        raise InputError(f"parameter set must be one of {tuple(PARAMETER_SETS)}; got {name_or_set!r}") from None


def roles(names) -> list:
    """Parameter roles of a skill sequence: a ``reach`` after a ``release`` is ``reach_final``."""
    out = []
    for k, name in enumerate(names):
        if name not in (*SKILLS, GENERIC):
            raise InputError(f"unknown skill name {name!r} (skills: {', '.join((*SKILLS, GENERIC))})")
        out.append("reach_final" if name == "reach" and "release" in names[:k] else name)
    return out


def nominal_tau(mode: str, tau_demonstration_s: float, params: SkillParameters) -> float:
    """``tau_rep`` (s) of the modes that need no rollout.

    ``"testing"``: 4 tau_dem; ``"industrial"``: tau_dem; ``"parameters"``:
    the parameter set's own ``tau_factor * tau_dem`` (Table 4.4). The
    collaborative mode depends on the reproduced speeds
    (:func:`lfdia_drake.mtm.reproduction.collaborative_tau`).
    """
    if mode == "testing":
        return TESTING_SLOWDOWN * tau_demonstration_s
    if mode == "industrial":
        return float(tau_demonstration_s)
    if mode == "parameters":
        return params.tau_factor * tau_demonstration_s
    raise InputError(f"mode must be one of {(*REPRODUCTION_MODES, 'parameters')} here; got {mode!r}")
