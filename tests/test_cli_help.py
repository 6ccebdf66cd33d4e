"""``lfdia --help`` is fast because building the parser imports nothing heavy (issue 24).

A property, not a timing: in a fresh interpreter, after every subcommand's
``--help`` the heavy packages are absent from ``sys.modules``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("numpy", "scipy", "pydrake", "matplotlib", "numba")

_PROBE = """
import contextlib, io, json, sys
from lfdia_drake.cli import main
out = io.StringIO()
with contextlib.redirect_stdout(out):
    try:
        main(sys.argv[1:])
    except SystemExit as exc:
        code = exc.code
print(json.dumps({"code": code, "help": out.getvalue(),
                  "heavy": sorted({m.split('.')[0] for m in sys.modules} & set(%r))}))
""" % (HEAVY,)


def _help_of(*argv):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", _PROBE, *argv, "--help"], capture_output=True, text=True,
                          env=env, timeout=120, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])




def test_top_level_help_imports_no_heavy_package():
    result = _help_of()
    assert result["code"] == 0
    assert "usage: lfdia" in result["help"]
    assert result["heavy"] == []


@pytest.mark.parametrize("command", ["learn", "rollout", "reproduce", "experiment", "gui", "hap", "ur-sim"])
def test_subcommand_help_imports_no_heavy_package(command):
    result = _help_of(command)
    assert result["code"] == 0
    assert f"usage: lfdia {command}" in result["help"]
    assert result["heavy"] == []


def test_every_subcommand_has_a_description():
    """`lfdia CMD --help` says what CMD does, not only its options (gui had none)."""
    from lfdia_drake.cli import build_parser

    action = next(a for a in build_parser()._actions if a.dest == "command")
    missing = [name for name, p in action.choices.items() if not p.description]
    assert missing == []


def test_learn_help_shows_the_fit_defaults():
    """The defaults come from the light settings module and match the fit's own dataclass."""
    from lfdia_drake.cdmp.single import FitSettings

    text = " ".join(_help_of("learn")["help"].split())
    assert f"(default {FitSettings().n_basis})" in text
    assert f"(default {FitSettings().stiffness})" in text


def test_the_lazy_cdmp_package_still_exports_its_names():
    import lfdia_drake.cdmp as cdmp
    from lfdia_drake.cdmp import model, state

    assert cdmp.CartesianDmp is model.CartesianDmp and cdmp.Rollout is state.Rollout
    for name in cdmp.__all__:
        assert getattr(cdmp, name) is not None, name
    assert set(cdmp.__all__) <= set(dir(cdmp))
    assert not hasattr(cdmp, "no_such_thing")
