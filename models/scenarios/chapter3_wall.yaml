# Thesis Chapter 3 validation scene (Fig. 3.3a): the arm, the workbench and
# the wall obstacle. The thesis used a UR5 in OpenRAVE; lfdia-drake uses
# the UR5e with its RG6 gripper throughout.
#
# Task space: the HAP reference example's UR5 grid (x 0.25..0.85,
# y -0.45..0.45, z 0.15..0.45 m in the arm's ROS base frame, step 0.1 m,
# tool pointing down plus four 45 deg tilts towards +-x and +-y), expressed
# in W (arm x = -W y): 10 x 7 x 4 positions x 5 orientations = 1,400 poses
# of the tool flange.
name: chapter3_wall
description: UR5e + RG6, workbench and the Chapter 3 wall (Fig. 3.3a, Table B.5)
robot: ur5e
gripper: rg6
directives:
- add_directives:
    file: package://lfdia_drake_models/ur5e_rg6.dmd.yaml
- add_directives:
    file: package://lfdia_drake_models/scenes/workbench_wall.dmd.yaml
initial_position: [0.0, -1.5707963267948966, 1.5707963267948966, -1.5707963267948966, -1.5707963267948966, 0.0]
initial_gripper_opening: 0.08
plant_time_step: 0.001
superquadrics:
- {name: wall, role: obstacle, a: 0.3, b: 0.03, c: 0.08, eps1: 0.1, eps2: 0.1, position: [0.0, -0.35, 0.087]}
task_space:
  lower: [-0.45, -0.85, 0.15]
  upper: [0.45, -0.25, 0.45]
  step: 0.1
  frame: flange
  orientations:
  - [0.0, 1.0, 0.0, 0.0]                    # tool z along -W z (down)
  - [0.0, 0.923879533, 0.0, -0.382683432]   # tilted 45 deg towards -x
  - [0.0, 0.923879533, 0.0, 0.382683432]    # towards +x
  - [-0.382683432, 0.923879533, 0.0, 0.0]   # towards +y
  - [0.382683432, 0.923879533, 0.0, 0.0]    # towards -y
