# Workpiece and assembly point of the pick-and-place task (thesis Section
# 4.4, Chapter 6): the 8 cm dice resting on the bench and the assembly jig.
# Their start poses are our choice (the thesis gives none): both behind the
# wall as seen from the arm, on either side of Table B.5's obstacle
# position [-0.05, -0.48] m, so a transfer passes the obstacle.
directives:
- add_model:
    name: dice
    file: package://lfdia_drake_models/workcell/dice.sdf
- add_weld:
    parent: world
    child: dice::dice
    X_PC:
      translation: [0.2, -0.6, 0.04]
- add_model:
    name: jig
    file: package://lfdia_drake_models/workcell/jig.sdf
- add_weld:
    parent: world
    child: jig::jig
    X_PC:
      translation: [-0.25, -0.6, 0.0]
