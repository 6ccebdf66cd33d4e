# The Chapter 3 wall scene (workbench_wall.dmd.yaml) with a post standing
# on the bench to the right of the arm's base, between the base and the
# wall's right end (ch3-validation, chapter3_post).
directives:
- add_directives:
    file: package://lfdia_drake_models/scenes/workbench_wall.dmd.yaml
- add_model:
    name: post
    file: package://lfdia_drake_models/workcell/post.sdf
- add_weld:
    parent: world
    child: post::post
    X_PC:
      translation: [0.25, -0.05, 0.0]
