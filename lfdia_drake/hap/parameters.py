"""HAP map parameters (thesis Section 3.3; values of the reference example, NOTES "HAP eps-GHA")."""

from __future__ import annotations

import dataclasses
import math

from lfdia_drake.common.errors import InputError
from lfdia_drake.robot.scenario import HapSettings

_DEFAULTS = HapSettings()

#: Neighbour pairs eps can bound (see HapParameters.eps_scope).
EPS_SCOPES = ("same_orientation", "tree")
#: Largest clearance margin accepted (m); also the horizon below which clearances are exact.
MAX_CLEARANCE_MARGIN_M = 0.05


@dataclasses.dataclass(frozen=True)
class HapParameters:
    """Granularity and search parameters of the eps-GHA map.

    Attributes
    ----------
    eps_rad : float
        eps of the eps-GHA: neighbouring poses must map to configurations
        within this L-infinity joint distance (rad).
    ball_radius_m : float
        Poses whose positions are at most this far apart (m) are neighbours
        in the task-space graph (orientation is not part of the distance).
    interpolation_step_rad : float
        Collision resolution of a joint segment: samples no more than this
        far apart in any joint (rad).
    n_subspaces : int
        Maximum number of distinct subspaces (maps) computed.
    n_roots : int
        Roots tried per subspace; the one with the lowest objective is kept.
    c_max : float
        Cost charged for every pose a map does not reach (rad), and the
        penalty for passing through a pose already mapped by an earlier
        subspace.
    zeta : float
        Roots of later subspaces must lie within this Euclidean joint
        distance (rad) of the first subspace's mean configuration.
    seed : int
        Seed of the root draws (maps are deterministic for a seed).
    clearance_margin_m : float
        A configuration whose signed distance to the static scene (robot-scene
        geometry pairs, Drake ``ComputeSignedDistancePairwiseClosestPoints``)
        is below this (m) counts as in collision, as does any contact or
        self-collision (``HasCollisions``). 0 keeps touching poses out too
        (clearance >= 0 is required). Applied to the mapped configurations
        (poses) and under run-time objects; segment interiors are checked
        for contact only, at ``interpolation_step_rad``.
    eps_scope : str
        Which neighbour pairs of a subspace eps bounds. "same_orientation"
        (default): every pair of mapped poses within ``ball_radius_m`` with
        the same orientation (a pose is mapped only if its configuration is
        within eps of all such neighbours already mapped). "tree": the
        spanning-tree edges only (the HAP reference implementation; other
        neighbour pairs may exceed eps). Pairs of different orientations
        are never bounded (see :func:`.bounds.neighbour_jumps`).
    """

    # defaults: the scenario schema's (one source of the NOTES values)
    eps_rad: float = _DEFAULTS.eps_rad
    ball_radius_m: float = _DEFAULTS.ball_radius_m
    interpolation_step_rad: float = _DEFAULTS.interpolation_step_rad
    n_subspaces: int = _DEFAULTS.n_subspaces
    n_roots: int = _DEFAULTS.n_roots
    c_max: float = _DEFAULTS.c_max
    zeta: float = _DEFAULTS.zeta
    seed: int = _DEFAULTS.seed
    clearance_margin_m: float = _DEFAULTS.clearance_margin_m
    eps_scope: str = _DEFAULTS.eps_scope

    def __post_init__(self):
        for name in ("eps_rad", "ball_radius_m", "interpolation_step_rad", "c_max", "zeta"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise InputError(f"HapParameters.{name} = {value!r}: must be a finite number > 0")
        for name in ("n_subspaces", "n_roots"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise InputError(f"HapParameters.{name} = {value!r}: must be an integer >= 1")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise InputError(f"HapParameters.seed = {self.seed!r}: must be an integer >= 0")
        m = self.clearance_margin_m
        if not (isinstance(m, (int, float)) and math.isfinite(m) and 0.0 <= m <= MAX_CLEARANCE_MARGIN_M):
            raise InputError(f"HapParameters.clearance_margin_m = {m!r}: must be a number in "
                             f"[0, {MAX_CLEARANCE_MARGIN_M}] m")
        if self.eps_scope not in EPS_SCOPES:
            raise InputError(f"HapParameters.eps_scope = {self.eps_scope!r}: expected one of {', '.join(EPS_SCOPES)}")

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict, *, where: str = "HAP parameters") -> "HapParameters":
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise InputError(f"{where}: unknown parameter(s) {', '.join(unknown)} (known: {', '.join(sorted(known))})")
        return cls(**data)
