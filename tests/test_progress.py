"""Progress shows on a terminal only, and never with --quiet."""

import os
import pty
import subprocess
import sys

from lfdia_drake.data import example_path


def _run_on_a_terminal(args, timeout=120):
    master, slave = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "lfdia_drake.cli", *args], stdin=slave, stdout=slave,
                            stderr=slave, close_fds=True)
    os.close(slave)
    out = b""
    try:
        while True:
            try:
                chunk = os.read(master, 4096)
            except OSError:
                break
            if not chunk:
                break
            out += chunk
    finally:
        proc.wait(timeout=timeout)
        os.close(master)
    return proc.returncode, out.decode(errors="replace")


def test_phases_on_a_terminal_and_silence_otherwise(tmp_path):
    demo = str(example_path("pick_and_place.csv"))
    code, text = _run_on_a_terminal(["inspect-demo", demo])
    assert code == 0 and "... reading" in text
    code, text = _run_on_a_terminal(["--quiet", "inspect-demo", demo])
    assert code == 0 and "... reading" not in text
    res = subprocess.run([sys.executable, "-m", "lfdia_drake.cli", "inspect-demo", demo], capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 0 and "..." not in res.stderr  # not a terminal: quiet


def test_a_long_experiment_ticks_on_a_terminal(tmp_path):
    code, text = _run_on_a_terminal(["experiment", "radial-vs-exact", "--out", str(tmp_path / "r")])
    assert code == 0 and "... experiment radial-vs-exact" in text and "done in" in text
