"""HAP map parameters (thesis Section 3.3; values of the reference example, NOTES "HAP eps-GHA")."""

from __future__ import annotations

import dataclasses
import math

from lfdia_drake.common.errors import InputError
from lfdia_drake.robot.scenario import HapSettings

_DEFAULTS = HapSettings()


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

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict, *, where: str = "HAP parameters") -> "HapParameters":
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise InputError(f"{where}: unknown parameter(s) {', '.join(unknown)} (known: {', '.join(sorted(known))})")
        return cls(**data)
