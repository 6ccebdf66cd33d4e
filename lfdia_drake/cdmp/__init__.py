"""Cartesian dynamic movement primitives (thesis Sections 3.1, 4.3, 5.4;
eqs. 3.2 to 3.7, 5.26, 5.27): RBF basis and canonical phase (:mod:`.basis`),
numerical differentiation (:mod:`.differentiation`), the model and its fit
(:mod:`.model`), state and rollout records (:mod:`.state`), Euler and RK4
rollouts with coupling (:mod:`.rollout`), JSON I/O (:mod:`.json_io`) and
single-CDMP learning from a file (:mod:`.single`).

Poses at this layer: positions (3,) m and quaternions (4,) (w, x, y, z) as
separate arrays.
"""

from lfdia_drake.cdmp.basis import ALPHA_S_DEFAULT, RbfBasis  # noqa: F401
from lfdia_drake.cdmp.json_io import load_cdmp, save_cdmp  # noqa: F401
from lfdia_drake.cdmp.model import WEIGHT_METHODS, CartesianDmp  # noqa: F401
from lfdia_drake.cdmp.state import DmpState, Rollout, angular_velocity  # noqa: F401

__all__ = ["CartesianDmp", "DmpState", "Rollout", "RbfBasis", "ALPHA_S_DEFAULT", "WEIGHT_METHODS",
           "angular_velocity", "load_cdmp", "save_cdmp"]
