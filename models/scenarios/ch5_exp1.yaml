# Thesis Section 5.5, experiment 1 (Fig. 5.6a, 5.7; Table B.3): a straight
# demonstration along x past one box-like obstacle. Cartesian only: no robot
# model is built, the end-effector superquadric is centred on the CDMP's
# tool frame (frame "flange", zero offset; Table B.3's x_0 = [0, 0, 0]).
# The field gains and CDMP parameters of Table B.3 live in
# lfdia_drake/experiments/ch5_tables.py (the scenario schema has no slot
# for them).
name: ch5_exp1
description: Chapter 5 experiment 1 (Table B.3) - straight path along x, one box-like obstacle
superquadrics:
- {name: end_effector, role: end_effector, frame: flange, a: 0.10, b: 0.10, c: 0.25, eps1: 1.0, eps2: 1.0, position: [0.0, 0.0, 0.0]}
- {name: obstacle, role: obstacle, a: 0.1, b: 0.5, c: 0.1, eps1: 0.1, eps2: 0.1, position: [0.5, 0.0, -0.35], quaternion: [1.0, 0.0, 0.0, 0.0]}
