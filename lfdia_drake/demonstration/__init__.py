"""Recorded demonstrations (thesis Sections 4.2, 6.3): the container, the CSV
interchange format, plausibility checks, synchronisation and cropping of
tracked series, and a synthetic pick-and-place generator
(:mod:`.synthetic`) for tests and examples.

Poses at this layer: arrays, positions (n, 3) m and quaternions (n, 4)
(w, x, y, z), world frame of the scene.
"""

from lfdia_drake.demonstration.checks import (  # noqa: F401
    QUAT_NORM_EXACT, QUAT_NORM_WARN, check_gripper, check_quaternion_norms, check_times,
)
from lfdia_drake.demonstration.container import DEVICE, POSE_FIELDS, BodyTrajectory, Demonstration  # noqa: F401
from lfdia_drake.demonstration.csv_format import (  # noqa: F401
    format_demonstration, read_demonstration, read_demonstration_with_columns, write_demonstration,
)

__all__ = [
    "BodyTrajectory", "Demonstration", "read_demonstration", "read_demonstration_with_columns",
    "write_demonstration", "format_demonstration", "check_quaternion_norms", "check_times",
    "check_gripper", "DEVICE", "POSE_FIELDS", "QUAT_NORM_EXACT", "QUAT_NORM_WARN",
]
