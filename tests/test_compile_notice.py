"""A cold numba cache announces its compile once; a warm one stays silent (issue 24)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# one small kernel, called from a fresh interpreter
_PROBE = """
import numpy as np
from lfdia_drake.fields import exact_distance_fast as f
S = np.zeros(17); S[3] = S[7] = S[11] = 1.0; S[12:15] = 1.0; S[15:17] = 2.0
print(f.support(S, 0.0, 0.0, 1.0, np.zeros(3)))
"""


def _run(cache_dir):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "NUMBA_CACHE_DIR": str(cache_dir)}
    return subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, env=env, timeout=300)


def test_the_first_compile_says_so_and_the_cached_run_does_not(tmp_path):
    from lfdia_drake.fields.compile_notice import MESSAGE

    cold = _run(tmp_path)
    assert cold.returncode == 0, cold.stderr
    assert float(cold.stdout) == 1.0  # h(n) of the unit ball at the origin along z
    assert cold.stderr.count(MESSAGE) == 1, cold.stderr  # once, though two kernels compiled
    assert any(tmp_path.rglob("*.nbi")), "numba wrote no cache"
    warm = _run(tmp_path)
    assert warm.returncode == 0, warm.stderr
    assert MESSAGE not in warm.stderr
