# Field gains of the example scene (scenario pick_place_example), the ones
# `lfdia example` uses (lfdia_drake.apps.example_job.BLOCK_GAINS): for
# `lfdia reproduce ... --gains` and `lfdia gui ... --gains`.
# Format (docs/formats.md, "Field gains YAML"): superquadric name of the
# scenario -> thesis eq. 5.19 gains. The block's repulsion is vertical only,
# so the field lifts the carried dice over the block instead of braking it.
schema: {name: lfdia.field_gains, version: 1}
block:
  lam: [0.0, 0.0, 20.0, 0.0, 0.0, 0.0]   # repulsive gains (x, y, z, roll, pitch, yaw)
  iota: 1.0
  eta: 1.0
