# Thesis Chapter 6 validation of the LfD-IA framework (Fig. 6.1, Table B.5):
# the Chapter 3 static environment plus the pick-and-place objects, the
# newly introduced obstacle as a dynamic object and Table B.5's
# superquadrics. Table B.5's end-effector shapes sit at x_TCP + k z, where
# the thesis' "TCP" is the tool flange (Section 6.2): frame "flange" here.
#
# Task space: our choice. Table B.5's voxel bounds (x 0.65..0.85,
# y -0.35..0.35, z 0.063..0.363 m, arm frame; in W x -0.35..0.35,
# y -0.85..-0.65) extended towards the arm to W y = -0.25 so the grid covers
# the transfer region; step 0.1 m as the voxel grid; orientations "roughly
# facing downward" in the perspective of the grasped workpiece (Section 6.2).
name: lfdia_validation
description: UR5e + RG6, workbench, wall, dice and jig; Chapter 6 / Table B.5
robot: ur5e
gripper: rg6
directives:
- add_directives:
    file: package://lfdia_drake_models/ur5e_rg6.dmd.yaml
- add_directives:
    file: package://lfdia_drake_models/scenes/workbench_wall.dmd.yaml
- add_directives:
    file: package://lfdia_drake_models/scenes/pick_place_objects.dmd.yaml
initial_position: [0.0, -1.5707963267948966, 1.5707963267948966, -1.5707963267948966, -1.5707963267948966, 0.0]
initial_gripper_opening: 0.1
workpiece_offset: [0.0, 0.0, 0.27]
plant_time_step: 0.001
dynamic_objects:
# Table B.5 "obstacle" (superquadric 0.033, 0.033, 0.09; eps 0.1, 1.0: a
# cylinder of radius 0.033 m and height 0.18 m) standing on the bench.
- {name: obstacle, shape: cylinder, size: [0.033, 0.18], position: [-0.05, -0.48, 0.09]}
superquadrics:
# end-effector shapes per skill (frame flange)
- {name: ee_moving, role: end_effector, frame: flange, skills: [move], a: 0.08, b: 0.04, c: 0.06, eps1: 0.1, eps2: 0.1, position: [0.0, 0.0, 0.25]}
- {name: ee_positioning, role: end_effector, frame: flange, skills: [position], a: 0.04, b: 0.04, c: 0.04, eps1: 0.1, eps2: 0.1, position: [0.0, 0.0, 0.27]}
- {name: ee_reaching, role: end_effector, frame: flange, skills: [reach, reach_final], a: 0.106, b: 0.021, c: 0.04, eps1: 0.1, eps2: 0.1, position: [0.0, 0.0, 0.18]}
- {name: ee_voxels, role: end_effector, frame: flange, skills: [move, release], a: 0.04, b: 0.04, c: 0.04, eps1: 0.1, eps2: 0.1, position: [0.0, 0.0, 0.27]}
# environment (frame world)
- {name: wall, role: obstacle, a: 0.3, b: 0.03, c: 0.08, eps1: 0.1, eps2: 0.1, position: [0.0, -0.35, 0.087]}
- {name: obstacle, role: obstacle, a: 0.033, b: 0.033, c: 0.09, eps1: 0.1, eps2: 1.0, position: [-0.05, -0.48, 0.09]}
- {name: workspace, role: workspace, a: 0.4, b: 0.4, c: 0.2, eps1: 0.1, eps2: 0.1, position: [0.0, -0.58, 0.213]}
# goal: Table B.5 puts it at x_TCP,T + 0.27 z, the workpiece at the end of
# the task; here the dice centre resting in the jig's recess.
- {name: goal, role: goal, a: 0.04, b: 0.04, c: 0.04, eps1: 0.1, eps2: 0.1, position: [-0.25, -0.6, 0.05]}
task_space:
  lower: [-0.35, -0.85, 0.063]
  upper: [0.35, -0.25, 0.363]
  step: 0.1
  frame: workpiece
  orientations:
  - [0.0, 1.0, 0.0, 0.0]
  - [0.0, 0.923879533, 0.0, -0.382683432]
  - [0.0, 0.923879533, 0.0, 0.382683432]
  - [-0.382683432, 0.923879533, 0.0, 0.0]
  - [0.382683432, 0.923879533, 0.0, 0.0]
