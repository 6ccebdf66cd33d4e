# Thesis Section 5.5, experiment 2 (Fig. 5.6b, 5.8, 5.9; Table B.4): the
# demonstration z = 0.2 + exp(-0.1 (t - T/2)^2), T = 20 s, x from 0.2 to
# 1.2 m, reproduced among three obstacles inside a workspace towards a goal.
# Cartesian only (no robot model); the end-effector superquadric is centred
# on the CDMP's tool frame. Field gains and CDMP parameters of Table B.4:
# lfdia_drake/experiments/ch5_tables.py.
#
# Table B.4 prints non-unit obstacle quaternions (w, x, y, z):
#   obstacle_1 [0.71, 0.5, 0.2, -0.3]   (norm 0.9403)
#   obstacle_2 [0.6, -0.2, 0.9, 0.5]    (norm 1.2083)
#   obstacle_3 [0.8, 0.1, -0.4, 0.2]    (norm 0.9220)
# They are stored here normalised (the same rotations).
#
# Note: the workspace's bottom face is at z = 0.1 m, where the end-effector's
# bottom also is at the start and at the goal (z = 0.2 - 0.1). The
# workspace's eps = 0.1 rounding makes these two poses 0.67 mm "outside"
# in the exact sense; the radial distance of eq. 5.13 reads 68 mm inside.
name: ch5_exp2
description: Chapter 5 experiment 2 (Table B.4) - three obstacles, workspace and goal
superquadrics:
- {name: end_effector, role: end_effector, frame: flange, a: 0.05, b: 0.05, c: 0.10, eps1: 1.0, eps2: 1.0, position: [0.0, 0.0, 0.0]}
- {name: obstacle_1, role: obstacle, a: 0.1, b: 0.08, c: 0.07, eps1: 0.5, eps2: 0.1, position: [0.45, 0.05, 0.25], quaternion: [0.755105535, 0.531764461, 0.212705784, -0.319058677]}
- {name: obstacle_2, role: obstacle, a: 0.05, b: 0.1, c: 0.08, eps1: 1.0, eps2: 0.1, position: [0.6, -0.1, 0.7], quaternion: [0.496563533, -0.165521178, 0.7448453, 0.413802944]}
- {name: obstacle_3, role: obstacle, a: 0.05, b: 0.1, c: 0.08, eps1: 1.0, eps2: 0.5, position: [0.8, 0.0, 0.7], quaternion: [0.867721831, 0.108465229, -0.433860916, 0.216930458]}
- {name: workspace, role: workspace, a: 0.6, b: 0.5, c: 0.5, eps1: 0.1, eps2: 0.1, position: [0.7, 0.0, 0.6], quaternion: [1.0, 0.0, 0.0, 0.0]}
- {name: goal, role: goal, a: 0.05, b: 0.05, c: 0.1, eps1: 1.0, eps2: 1.0, position: [1.2, 0.0, 0.2], quaternion: [1.0, 0.0, 0.0, 0.0]}
