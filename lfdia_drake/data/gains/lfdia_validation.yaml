# Field gains of the Chapter 6 validation (thesis Table B.5, "Wrenches"), for
# scenario lfdia_validation_reproduce: `lfdia reproduce ... --gains` and
# `lfdia experiment ch6-validation`. Format: docs/formats.md, "Field gains
# YAML". Table B.5's beta is the direction exponent, `iota` here (as in
# lfdia_drake/experiments/ch5_tables.py). "voxels" is not a scenario shape:
# it names the HAP map's complement of R* (`lfdia reproduce --map`).
# Table B.5 gives the obstacle's yaw gain as -1000; gains here are >= 0
# (thesis eq. 5.19's repulsion is along the distance gradient), so its
# magnitude is used: the sign would turn the carried workpiece towards the
# obstacle instead of away from it.
schema: {name: lfdia.field_gains, version: 1}
wall:
  lam: [4.0, 4.0, 0.0, 0.0, 0.0, 500.0]
  iota: 1.0
  eta: 1.0
obstacle:
  lam: [4.0, 4.0, 0.0, 0.0, 0.0, 1000.0]
  iota: 1.0
  eta: 1.0
voxels:
  lam: [0.0, 0.0, 5.0, 0.0, 0.0, 0.0]
  iota: 1.0
  eta: 1.0
workspace:
  lam: [0.0, 0.0, 5.0, 0.0, 0.0, 0.0]
  iota: 1.0
  eta: 1.0
# Table B.5's goal (kappa [100, 100, 0, 50, 50, 50], c0 = 0.01 m, on a 4 cm
# cube at the final workpiece pose) is left out: with it (eq. 5.26,
# velocity level, as here) the positioning skill of the Chapter 6
# reproduction peaks at 0.62 m/s and ends 31 mm from its goal, without it
# at 0.017 m/s and 0.5 mm (NumPy reproduction, 2026-12-21). To try it, add
#   goal: {kappa: [100.0, 100.0, 0.0, 50.0, 50.0, 50.0], c0: 0.01}
