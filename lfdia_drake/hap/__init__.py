"""HAP eps-Gromov-Hausdorff map of reproducible motions (thesis Chapter 3).

- Section 3.2, Problem 1: the region R* of the task space in which every
  demonstrated motion maps to a short, smooth, collision-free joint path of
  the reproducing UR5e.
- Section 3.3: HAP's eps-GHA map generation over a discretised task space
  (:func:`build_hap_map`), R* as the subspace of largest coverage, the
  failure classes of Fig. 3.4 (:data:`STATUS_NAMES`; "collision" includes
  coming closer than ``clearance_margin_m`` to the scene, Drake signed
  distance) and the update for dynamic objects
  (:meth:`HapMap.set_dynamic_object`). eps bounds every same-orientation
  neighbour pair of a subspace (``eps_scope``); :mod:`.bounds` measures
  what a map bounds.
- Section 7.2.3: several nominal directions, one map and R* each
  (:mod:`.directions`, :class:`MultiDirectionMap`).
- Section 3.5: the motion generator that keeps a reproduced Cartesian
  trajectory inside R* (:mod:`lfdia_drake.hap.motion`).
- Section 3.6.1: the validation experiment (``lfdia experiment ch3-validation``).

HAP is Sukkar et al., arXiv 2209.04800; the NOTES list the reference
implementation's parameters (:class:`HapParameters` defaults).
"""

from lfdia_drake.hap.builder import build_hap_map
from lfdia_drake.hap.directions import MultiDirectionMap, build_direction_maps, load_map_file
from lfdia_drake.hap.map import COLLISION, CONFIGURATION_CHANGE, REPRODUCIBLE, STATUS_NAMES, UNREACHABLE, HapMap
from lfdia_drake.hap.parameters import HapParameters
from lfdia_drake.hap.task_space import HapTaskSpace, task_space_of

__all__ = [
    "COLLISION", "CONFIGURATION_CHANGE", "REPRODUCIBLE", "STATUS_NAMES", "UNREACHABLE",
    "HapMap", "HapParameters", "HapTaskSpace", "build_hap_map", "task_space_of",
    "MultiDirectionMap", "build_direction_maps", "load_map_file",
]
