"""Warnings from a command reach the user as one ``warning: ...`` line on stderr;
``--debug`` keeps Python's form with the file and line (issue 24)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# a command that warns (twice, a message over two lines) in place of generate-demo's
_PROBE = """
import sys, warnings
from lfdia_drake.cli import demo_commands, main

def warn(args):
    warnings.warn("first line\\n  second line", UserWarning)
    print("done")
    return 0

demo_commands.cmd_generate = warn
sys.exit(main(sys.argv[1:]))
"""


def _run(*argv, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("PYTHONWARNINGS", None)
    return subprocess.run([sys.executable, "-c", _PROBE, *argv], capture_output=True, text=True, env=env,
                          timeout=120, cwd=tmp_path)


def test_a_warning_is_one_line_on_stderr(tmp_path):
    done = _run("generate-demo", "--out", "x.csv", tmp_path=tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout == "done\n"
    assert done.stderr == "warning: first line second line\n"


def test_debug_keeps_pythons_form(tmp_path):
    done = _run("--debug", "generate-demo", "--out", "x.csv", tmp_path=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "UserWarning: first line" in done.stderr
    line = next(n for n, text in enumerate(_PROBE.splitlines(), 1) if "warnings.warn(" in text)
    assert f"<string>:{line}: UserWarning" in done.stderr  # Python's file:line form
    assert not done.stderr.startswith("warning: ")
