# Thesis Section 4.4 pick-and-place (Fig. 4.7): UR5e + RG6 on the
# workbench with the 8 cm dice and the assembly jig, no wall.
name: pick_place
description: UR5e + RG6, workbench, dice and jig (Section 4.4, Fig. 4.7)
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
- add_directives:
    file: package://lfdia_drake_models/scenes/pick_place_objects.dmd.yaml
initial_gripper_opening: 0.1
workpiece_offset: [0.0, 0.0, 0.27]
