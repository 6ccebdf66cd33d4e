"""``lfdia --help`` and each subcommand's ``--help``: wall time per call (issue 24).

Each call is a fresh ``python -m lfdia_drake.cli ... --help`` process (what a
user types), repeated REPEATS times like hyperfine; prints a Markdown table
of median and max wall seconds and the load average. Also prints which heavy
packages (NumPy, SciPy, Drake, matplotlib, numba) the parser build imports.
Run: ``python benchmarks/bench_cli_help.py [REPEATS]``.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time

COMMANDS = [[], ["learn"], ["rollout"], ["example"], ["reproduce"], ["experiment"], ["gui"], ["hap"], ["ur-sim"]]
HEAVY = ("numpy", "scipy", "pydrake", "matplotlib", "numba")


def wall_seconds(argv, repeats):
    times = []
    for _ in range(repeats):
        tic = time.perf_counter()
        subprocess.run([sys.executable, "-m", "lfdia_drake.cli", *argv, "--help"], check=True,
                       stdout=subprocess.DEVNULL)
        times.append(time.perf_counter() - tic)
    return times


def heavy_imports():
    code = ("import sys\nfrom lfdia_drake.cli import build_parser\nbuild_parser()\n"
            f"print(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r})))")
    return subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout.strip()


def main():
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 10
    python_only = []
    for _ in range(repeats):
        tic = time.perf_counter()
        subprocess.run([sys.executable, "-c", "pass"], check=True)
        python_only.append(time.perf_counter() - tic)
    print(f"load average {os.getloadavg()[0]:.1f}, {repeats} runs each; heavy packages imported by the "
          f"parser: {heavy_imports()}\n")
    print("| command | median wall (s) | max wall (s) |\n|---|---|---|")
    print(f"| `python -c pass` (interpreter alone) | {statistics.median(python_only):.2f} | "
          f"{max(python_only):.2f} |")
    for argv in COMMANDS:
        times = wall_seconds(argv, repeats)
        name = " ".join(["lfdia", *argv, "--help"])
        print(f"| `{name}` | {statistics.median(times):.2f} | {max(times):.2f} |")


if __name__ == "__main__":
    main()
