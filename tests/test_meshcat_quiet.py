"""A batch job's Meshcat (it only records a replay) does not print its URL (issue 24)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_PROBE = """
import sys
from lfdia_drake.diagrams.meshcat_tools import start_meshcat
meshcat = start_meshcat(announce=sys.argv[1] == "yes")
print("url", meshcat.web_url())
"""


def _stderr(announce):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", _PROBE, announce], capture_output=True, text=True, env=env,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("url http://localhost:")
    return done.stderr


def test_the_url_is_announced_only_when_asked():
    assert "Meshcat listening for connections" in _stderr("yes")  # Drake's own line: the probe sees it
    assert "Meshcat listening" not in _stderr("no")
