# Thesis Chapter 6 reproduction scene (Section 6.4, Table B.5): the scene of
# `lfdia_validation` without the dice and the jig welded in. In a
# reproduction the station simulates them itself, the dice as a free body at
# the (relocated) workpiece pose and the jig at the (relocated) assembly
# point, so a welded copy at the demonstrated poses would be in the way; and
# HAP's map is computed on the static environment of Section 3.6 (bench and
# wall, Section 6.2) plus the newly introduced obstacle. Everything else
# (task space, Table B.5's superquadrics) is `lfdia_validation`'s; keep the
# two in step (tests/test_ch6_validation.py compares them), apart from the
# environment shapes' `skills` lists, which say where Section 6.4 uses them:
# wall and obstacle in moving, positioning and the final reach ("the
# initial reaching skill produces reproducible motion"), the goal in
# positioning (Table B.5 puts it at the task's final workpiece pose) and the
# workspace in the final reach (Fig. 6.10h: "a translational deviation is
# induced to prevent the robot from exiting the predefined workspace").
# Table B.5's workspace floor (z = 0.013 m) lies above the carried shapes
# while the dice is on the bench or in the jig in this model (the workpiece
# frame is 0.27 m below the flange, the dice's bottom face here), so a
# workspace in grasping, moving or positioning would start violated.
name: lfdia_validation_reproduce
description: UR5e + RG6, workbench, wall and the new obstacle; Chapter 6 reproduction (Table B.5)
robot: ur5e
gripper: rg6
directives:
- add_directives:
    file: package://lfdia_drake_models/ur5e_rg6.dmd.yaml
- add_directives:
    file: package://lfdia_drake_models/scenes/workbench_wall.dmd.yaml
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
- {name: wall, role: obstacle, skills: [move, position, reach_final], a: 0.3, b: 0.03, c: 0.08, eps1: 0.1, eps2: 0.1, position: [0.0, -0.35, 0.087]}
- {name: obstacle, role: obstacle, skills: [move, position, reach_final], a: 0.033, b: 0.033, c: 0.09, eps1: 0.1, eps2: 1.0, position: [-0.05, -0.48, 0.09]}
- {name: workspace, role: workspace, skills: [reach_final], a: 0.4, b: 0.4, c: 0.2, eps1: 0.1, eps2: 0.1, position: [0.0, -0.58, 0.213]}
# goal: Table B.5 puts it at x_TCP,T + 0.27 z, the workpiece at the end of
# the task; here the dice centre resting in the jig's recess.
- {name: goal, role: goal, skills: [position], a: 0.04, b: 0.04, c: 0.04, eps1: 0.1, eps2: 0.1, position: [-0.25, -0.6, 0.01]}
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
