# Static environment of thesis Chapter 3 (Fig. 3.3a), reused in Chapter 6
# (Section 6.2, "the same static environment as introduced in Section 3.6"):
# the workbench and the wall obstacle at Table B.5's pose, centre
# [0.0, -0.35, 0.087] m (its model frame is on the bench below the centre).
directives:
- add_model:
    name: workbench
    file: package://lfdia_drake_models/workcell/workbench.sdf
- add_weld:
    parent: world
    child: workbench::workbench
    X_PC:
      translation: [0.0, -0.35, 0.0]
- add_model:
    name: wall
    file: package://lfdia_drake_models/workcell/wall.sdf
- add_weld:
    parent: world
    child: wall::wall
    X_PC:
      translation: [0.0, -0.35, 0.0]
