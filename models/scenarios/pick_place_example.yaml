# The README's main job: the shipped pick-and-place demonstration
# (lfdia_drake/data/demonstrations/pick_and_place.csv, recorded in this
# world frame: UR5e base at the origin, bench top at z = 0) reproduced in a
# changed scene. The workpiece and jig are relocated by the job itself
# (their new poses are arguments; the closed-loop station adds the free
# dice and the jig there); this file adds what the demonstration did not
# have: a block standing on the bench under the move, as a dynamic object
# of the station and as a superquadric of the potential field, and the
# skill-dependent end-effector shapes (Section 6.4, Fig. 6.8).
name: pick_place_example
description: UR5e + RG6 on the workbench with a new block under the move (README main job)
robot: ur5e
gripper: rg6
directives:
- add_directives:
    file: package://lfdia_drake_models/ur5e_rg6.dmd.yaml
- add_model:
    name: workbench
    file: package://lfdia_drake_models/workcell/workbench.sdf
- add_weld:
    parent: world
    child: workbench::workbench
    X_PC:
      translation: [0.0, -0.35, 0.0]
initial_gripper_opening: 0.1
workpiece_offset: [0.0, 0.0, 0.27]
dynamic_objects:
# a 10 x 10 x 12 cm block standing on the bench
# (its pose is anchored here and reused by the block's superquadric below)
- {name: block, shape: box, size: [0.10, 0.10, 0.12], position: &block_position [0.50, -0.045, 0.06]}
superquadrics:
# the gripper's fingers holding the 8 cm dice, centred on the RG6 TCP
# (0.23 m from the flange): a rounded box 12 x 12 x 14 cm
- {name: ee_carrying, role: end_effector, frame: flange, skills: [move, position], a: 0.06, b: 0.06, c: 0.07, eps1: 0.3, eps2: 0.3, position: [0.0, 0.0, 0.23]}
# the empty gripper after the release (Table B.5's reaching shape, 0.18 m
# from the flange): the final reach's scene
- {name: ee_gripper, role: end_effector, frame: flange, skills: [reach_final], a: 0.106, b: 0.021, c: 0.04, eps1: 0.1, eps2: 0.1, position: [0.0, 0.0, 0.18]}
# the block as a box-like superquadric
- {name: block, role: obstacle, a: 0.05, b: 0.05, c: 0.06, eps1: 0.1, eps2: 0.1, position: *block_position}
