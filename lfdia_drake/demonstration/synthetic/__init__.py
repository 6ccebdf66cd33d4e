"""Synthetic pick-and-place demonstrations with known ground truth: a scene
sampler and timeline (:mod:`.plan`), minimum-jerk pose segments
(:mod:`.minimum_jerk`), the device script (:mod:`.script`) and the
generator (:mod:`.generator`). Used for the shipped examples and tests;
independent checks use hand-made trajectories instead.
"""

from lfdia_drake.demonstration.synthetic.generator import (  # noqa: F401
    GroundTruth, SyntheticParams, generate_pick_and_place,
)
