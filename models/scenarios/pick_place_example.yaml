# The README's main job: the shipped pick-and-place demonstration
# (lfdia_drake/data/demonstrations/pick_and_place.csv, recorded in this
# world frame: UR5e base at the origin, bench top at z = 0) reproduced in a
# changed scene. The workpiece and jig are relocated by the job itself
# (their new poses are arguments, not scene models: the station does not
# simulate grasping yet), so the scene holds the robot and the bench.
name: pick_place_example
description: UR5e + RG6 on the workbench (README main job)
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
