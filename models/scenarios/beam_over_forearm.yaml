# Link repulsion (issue 23, item 1; thesis 7.2.3 "an extension to link
# collision"): the README's pick-and-place scene without the block and with
# a short bar at shoulder height (10 x 4 x 4 cm, its underside 0.60 m above
# the bench) where the forearm's wrist-1 end sweeps down during the first
# reach. The end-effector (gripper) passes 0.2 m and more below it, so its
# own field sees nothing; the forearm ploughs 39 mm into it (Drake signed
# distance of the URDF's forearm_j4 collision cylinder), and `lfdia
# reproduce --link-repulsion lfdia_drake/data/gains/beam_over_forearm_links.yaml`
# lets the links' fields bend the tool path around it.
name: beam_over_forearm
description: UR5e + RG6 on the workbench with a bar in the forearm's path (link repulsion, issue 23)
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
initial_gripper_opening: 0.1
workpiece_offset: [0.0, 0.0, 0.27]
dynamic_objects:
- {name: bar, shape: box, size: [0.10, 0.04, 0.04], position: &bar_position [0.26, -0.20, 0.62]}
superquadrics:
# the gripper's fingers holding the 8 cm dice, centred on the RG6 TCP
# (0.23 m from the flange): a rounded box 12 x 12 x 14 cm
- {name: ee_carrying, role: end_effector, frame: flange, skills: [move, position], a: 0.06, b: 0.06, c: 0.07, eps1: 0.3, eps2: 0.3, position: [0.0, 0.0, 0.23]}
# the empty gripper after the release (Table B.5's reaching shape, 0.18 m
# from the flange): the final reach's scene
- {name: ee_gripper, role: end_effector, frame: flange, skills: [reach_final], a: 0.106, b: 0.021, c: 0.04, eps1: 0.1, eps2: 0.1, position: [0.0, 0.0, 0.18]}
# the bar as a box-like superquadric (its obstacle for the link and end-effector fields)
- {name: bar, role: obstacle, a: 0.05, b: 0.02, c: 0.02, eps1: 0.1, eps2: 0.1, position: *bar_position}
