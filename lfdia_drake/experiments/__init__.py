"""Reproductions of the thesis' experiments; each module has ``run(out_dir)``.

:data:`EXPERIMENTS` is the registry behind ``lfdia experiment NAME --out DIR``:
experiment name -> module path. Each module's ``run(out_dir)`` writes
``out_dir/report.json`` (with a ``schema`` field) and its plots, and returns
the report dict. To add an experiment, add one line here.
"""

EXPERIMENTS = {
    "ch3-validation": "lfdia_drake.experiments.ch3_validation",
    "ch4-mtm": "lfdia_drake.experiments.ch4_mtm",
    "ch5-exp1": "lfdia_drake.experiments.ch5_exp1",
    "ch5-exp2": "lfdia_drake.experiments.ch5_exp2",
    # the Chapter 6 experiment runs the main job's path (apps.reproduce_job), so it lives beside it
    "ch6-validation": "lfdia_drake.apps.ch6_validation",
    "radial-vs-exact": "lfdia_drake.experiments.radial_vs_exact",
}
