# The ch3-validation scene: thesis Fig. 3.3a's bench and wall plus a post
# (0.12 x 0.12 x 0.8 m) on the bench right of the base, centre
# (0.25, -0.05) m. In the plain wall scene a UR5e follows any tool-down
# loop around the wall without a configuration change (its "normal" and
# "over the head" arms are both free almost everywhere); the post blocks
# the normal arm's upper arm for tool poses right of the wall's end, so a
# loop around that end cannot be followed without turning the shoulder
# (see lfdia_drake/experiments/ch3_validation.py).
#
# Task space: chapter3_wall's grid widened to x 0.55 m so that the wall's
# right end and the post's shadow are on the map: 11 x 7 x 4 positions x
# 5 orientations = 1,540 poses of the tool flange.
name: chapter3_post
description: UR5e + RG6, workbench, the Chapter 3 wall and a post right of the base (ch3-validation)
robot: ur5e
gripper: rg6
directives:
- add_directives:
    file: package://lfdia_drake_models/ur5e_rg6.dmd.yaml
- add_directives:
    file: package://lfdia_drake_models/scenes/workbench_wall_post.dmd.yaml
initial_position: [0.0, -1.5707963267948966, 1.5707963267948966, -1.5707963267948966, -1.5707963267948966, 0.0]
initial_gripper_opening: 0.08
plant_time_step: 0.001
superquadrics:
- {name: wall, role: obstacle, a: 0.3, b: 0.03, c: 0.08, eps1: 0.1, eps2: 0.1, position: [0.0, -0.35, 0.087]}
- {name: post, role: obstacle, a: 0.06, b: 0.06, c: 0.4, eps1: 0.1, eps2: 0.1, position: [0.25, -0.05, 0.4]}
task_space:
  lower: [-0.45, -0.85, 0.15]
  upper: [0.55, -0.25, 0.45]
  step: 0.1
  frame: flange
  orientations:
  - [0.0, 1.0, 0.0, 0.0]                    # tool z along -W z (down)
  - [0.0, 0.923879533, 0.0, -0.382683432]   # tilted 45 deg towards -x
  - [0.0, 0.923879533, 0.0, 0.382683432]    # towards +x
  - [-0.382683432, 0.923879533, 0.0, 0.0]   # towards +y
  - [0.382683432, 0.923879533, 0.0, 0.0]    # towards -y
