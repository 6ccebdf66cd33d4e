"""Robust reproduction (thesis Chapter 5): superquadrics (:mod:`.superquadric`,
eqs. 5.1 to 5.8), radial Euclidean distances (:mod:`.radial_distance`,
eqs. 5.12 to 5.14), the exact distance by GJK and local search
(:mod:`.exact_distance`), certified path clearance (:mod:`.path_clearance`),
dynamic potential fields (:mod:`.potential_fields`, eqs. 5.15 to 5.27),
field scenes from scenario files (:mod:`.scene`) and coupled rollouts
(:mod:`.coupled_rollout`).

Poses at this layer: position p (3,) m with a rotation matrix R (3, 3), the
form the distance and gradient formulas use.
"""

from lfdia_drake.fields.potential_fields import FieldShape, PotentialField  # noqa: F401
from lfdia_drake.fields.radial_distance import EndEffectorShape, radial_distance  # noqa: F401
from lfdia_drake.fields.superquadric import Superquadric  # noqa: F401
