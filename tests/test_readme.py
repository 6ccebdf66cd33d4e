"""The README's "Using it" block runs as written, in order, from a fresh clone (issue 24).

The block is read from README.md (so the test follows the README, not a
copy of it); each line runs in a temporary folder holding what a clone
has at its root for these lines (``lfdia_drake/data``), with ``lfdia``
being this checkout's CLI. Lines that need a second shell or run until
Ctrl-C are marked here, by kind:

* ``lfdia gui``: run with ``--duration`` (a few seconds) unless it has one;
  it must start, serve and exit 0.
* ``lfdia ur-sim``, ``--backend rtde`` and ``--track``: skipped, they need each other
  (the stand-in in one shell, the arm run in another); the RTDE path is run
  against the stand-in in tests/test_rtde_reproduce_cli.py.
"""

from __future__ import annotations

import fnmatch
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
GUI_SECONDS = "2"


def using_it_lines() -> list:
    """The commands of the first code block under '## Using it', continuation lines joined, comments cut."""
    text = (ROOT / "README.md").read_text()
    section = text.split("\n## Using it\n", 1)[1]
    block = re.search(r"^```\n(.*?)^```", section, flags=re.S | re.M).group(1)
    lines = []
    for raw in block.replace("\\\n", " ").splitlines():
        line = re.sub(r"\s+#.*$", "", raw).strip()
        if line:
            lines.append(line)
    return lines


def _kind(argv) -> str:
    if argv[1] == "ur-sim" or "--backend" in argv and argv[argv.index("--backend") + 1] == "rtde" \
            or "--track" in argv:  # a tracked reproduction listens to the stand-in's LCM poses
        return "needs a second shell"
    if argv[1] == "gui":
        return "gui"
    return "run"


def test_the_block_is_what_this_test_expects():
    """Every line is an `lfdia` command, and only the stand-in's lines and their clients are skipped (a new
    kind fails here)."""
    lines = using_it_lines()
    assert len(lines) >= 10
    argvs = [shlex.split(line) for line in lines]
    assert all(a[0] == "lfdia" for a in argvs), lines
    skipped = [a[1] for a in argvs if _kind(a) == "needs a second shell"]
    assert skipped == ["ur-sim", "ur-sim", "reproduce", "reproduce"]


def test_every_file_the_block_writes_is_ignored_by_git():
    patterns = [p.strip() for p in (ROOT / ".gitignore").read_text().splitlines()
                if p.strip() and not p.startswith("#")]
    for argv in map(shlex.split, using_it_lines()):
        if "--out" not in argv:
            continue
        out = argv[argv.index("--out") + 1]
        top = out.split("/")[0] + ("/" if "/" in out else "")
        assert any(fnmatch.fnmatch(top, p) for p in patterns), f"{out} is not in .gitignore"


@pytest.mark.timeout(1500)
def test_the_using_it_block_runs_as_written_in_order(tmp_path):
    shutil.copytree(ROOT / "lfdia_drake" / "data", tmp_path / "lfdia_drake" / "data")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    ran = []
    for line in using_it_lines():
        argv = shlex.split(line)
        kind = _kind(argv)
        if kind == "needs a second shell":
            continue
        if kind == "gui" and "--duration" not in argv:
            argv += ["--duration", GUI_SECONDS]
        done = subprocess.run([sys.executable, "-m", "lfdia_drake.cli", *argv[1:]], cwd=tmp_path, env=env,
                              capture_output=True, text=True, timeout=900, stdin=subprocess.DEVNULL)
        assert done.returncode == 0, f"{line}\nexit {done.returncode}\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}"
        assert "Traceback" not in done.stderr, f"{line}\n{done.stderr[-2000:]}"
        ran.append(argv[1])
        if "--out" in argv:
            assert (tmp_path / argv[argv.index("--out") + 1]).exists(), line
    assert ran.count("gui") == 2 and "reproduce" in ran and "hap" in ran
    # what the lines said they did
    assert (tmp_path / "out" / "rep" / "report.json").is_file()
    assert (tmp_path / "out" / "wall.npz").is_file()
