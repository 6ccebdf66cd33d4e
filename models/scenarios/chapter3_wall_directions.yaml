# The Chapter 3 wall scene (chapter3_wall.yaml) with two nominal directions
# (thesis Section 7.2.3: "define multiple task spaces with the required
# nominal directions"): the tool pointing down (chapter3_wall's task space:
# down plus four 45 deg tilts, 1,400 poses) and the tool horizontal, pointing
# along -W y towards and over the wall (horizontal plus 45 deg turns towards
# -x and +x and 45 deg down, 1,120 poses), on the same 0.1 m grid. `lfdia hap`
# builds one R* per direction into one file; `lfdia gui` chooses the
# direction from the device's orientation (with hysteresis) and shows red
# what the branch the demonstration is on cannot reach.
name: chapter3_wall_directions
description: UR5e + RG6, workbench and the Chapter 3 wall; tool down and tool horizontal (two task spaces)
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
task_spaces:
- name: down
  direction: [0.0, 0.0, -1.0]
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
- name: horizontal
  direction: [0.0, -1.0, 0.0]
  lower: [-0.45, -0.85, 0.15]
  upper: [0.45, -0.25, 0.45]
  step: 0.1
  frame: flange
  orientations:
  - [0.707106781, 0.707106781, 0.0, 0.0]    # tool z along -W y (Rx 90 deg)
  - [0.653281482, 0.653281482, 0.270598050, 0.270598050]    # turned 45 deg about W z towards +x
  - [0.653281482, 0.653281482, -0.270598050, -0.270598050]  # towards -x
  - [0.382683432, 0.923879533, 0.0, 0.0]    # 45 deg down (Rx 135 deg)
