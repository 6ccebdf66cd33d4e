"""Memory and time of long demonstrations (issue: bounded memory for an hour at 100 Hz or more).

Side by side in one run, each measurement in a fresh process (peak RSS of
that child, from getrusage):

* reading a CSV: the fast reader (numpy.loadtxt) against the exact
  row-by-row reader, the baseline and the only reader before;
* fitting least-squares weights: chunked normal equations against the
  one-shot dense feature matrix (the baseline formula) at N = 1000;
* ``lfdia learn`` end to end (MTM-1 task, basis count capped).

Run: ``.venv/bin/python benchmarks/bench_long_demo.py [ROWS ...]`` (default
100000 1000000). Figures go to docs/benchmarks.md.
"""

from __future__ import annotations

import platform
import subprocess
import sys
import tempfile
from pathlib import Path

MAKE = """
import numpy as np, sys
from lfdia_drake.data import example_path
from lfdia_drake.demonstration import read_demonstration, write_demonstration, Demonstration, BodyTrajectory
d = read_demonstration(example_path("pick_and_place.csv")); n = int(sys.argv[1])
def tile(a):
    return np.concatenate([a, a[::-1]] * (n // (2 * len(a)) + 1))[:n]
bodies = {k: BodyTrajectory(tile(b.positions), tile(b.quaternions), name=k) for k, b in d.bodies.items()}
write_demonstration(sys.argv[2], Demonstration(np.arange(n) * 0.01, bodies, tile(d.gripper), "long"))
"""
READ_FAST = "import sys; from lfdia_drake.demonstration import read_demonstration; read_demonstration(sys.argv[1])"
READ_EXACT = ("import sys; from pathlib import Path; from lfdia_drake.demonstration.csv_format import _read_exactly;"
              "_read_exactly(Path(sys.argv[1]), extra_columns=(), min_samples=2, required_bodies=('device',))")
FIT = """
import sys, numpy as np
from lfdia_drake.cdmp.basis import RbfBasis, fit_weights_lstsq
m, N = int(sys.argv[1]), 1000
s = np.exp(-6.9 * np.linspace(0, 1, m)); f = np.random.default_rng(0).normal(size=(m, 6)); b = RbfBasis(N)
if sys.argv[2] == "dense":
    phi = b.features(s); np.linalg.solve(phi.T @ phi + 1e-10 * np.eye(N), phi.T @ f)
else:
    fit_weights_lstsq(b, s, f)
"""


# ru_maxrss of RUSAGE_CHILDREN is the largest child so far, so each case runs
# under its own small wrapper process whose only child is the case.
WRAP = ("import resource, subprocess, sys, time; t = time.perf_counter();"
        "rc = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL).returncode;"
        "print(time.perf_counter() - t, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, rc)")


def measure(args) -> tuple:
    """(wall s, peak RSS MB, return code) of one fresh child process."""
    out = subprocess.run([sys.executable, "-c", WRAP, *args], capture_output=True, text=True, check=True).stdout
    wall, kb, rc = out.split()
    return float(wall), int(kb) / 1024.0, int(rc)


def main(rows) -> None:
    py = sys.executable
    print(f"machine: {platform.machine()}, {platform.processor() or '?'}, Python {platform.python_version()}")
    with tempfile.TemporaryDirectory() as tmp:
        for n in rows:
            csv = Path(tmp) / f"demo_{n}.csv"
            subprocess.run([py, "-c", MAKE, str(n), str(csv)], check=True)
            print(f"\n{n} rows ({csv.stat().st_size / 1e6:.0f} MB CSV, {n / 100 / 60:.0f} min at 100 Hz)")
            cases = [("read, exact reader (baseline)", [py, "-c", READ_EXACT, str(csv)]),
                     ("read, fast reader", [py, "-c", READ_FAST, str(csv)]),
                     ("fit N=1000, dense features (baseline)", [py, "-c", FIT, str(n), "dense"]) if n <= 200_000 else None,
                     ("fit N=1000, chunked sparse", [py, "-c", FIT, str(n), "chunked"]),
                     ("lfdia learn (task)", [py, "-m", "lfdia_drake.cli", "--quiet", "learn", str(csv), "--out",
                                             str(Path(tmp) / "t.json")])]
            for case in filter(None, cases):
                wall, peak, rc = measure(case[1])
                print(f"  {case[0]:<32} {wall:7.1f} s  peak {peak:7.0f} MB  rc {rc}")


if __name__ == "__main__":
    main([int(a) for a in sys.argv[1:]] or [100_000, 1_000_000])
