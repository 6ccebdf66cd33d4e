#!/usr/bin/env bash
# Issue 18's target "the hardware tests pass 5 times in a row at load 4": the RTDE, hardware and stand-in tests
# (tests/test_rtde_*.py tests/test_hardware_*.py tests/test_ur_sim_*.py, each run with the real ur_rtde client
# against `lfdia ur-sim` where it needs an arm), N times in a row, each run beside HOGS CPU-bound processes in
# sessions of their own, one test at a time (2 hogs + the stand-in, the Diagram and the 500 Hz sender: a load
# of about 4 on this 2-core machine). Pass/fail, wall and CPU time and the load per run, then a summary; exits 1
# if any run failed. benchmarks/suite_under_load.sh does the runs; logs in ${OUT:-/tmp/hardware_tests_under_load}.
#
#   benchmarks/hardware_tests_under_load.sh [N=5] [HOGS=2] [-- extra pytest arguments, e.g. -k tracked]
#
# WORKERS (default 0: serial) sets pytest-xdist's -n; PYTHON the interpreter (default .venv/bin/python);
# TESTS (space-separated, globs allowed) other test files, e.g. TESTS=tests/test_rtde_tracked_live.py.
# Takes about 15 to 25 min a run beside two hogs: a shared machine's other users load it more.
set -uo pipefail
cd "$(dirname "$0")/.."
N=${1:-5}
HOGS=${2:-2}
shift $(( $# < 2 ? $# : 2 ))
[ "${1:-}" = "--" ] && shift
# shellcheck disable=SC2206  # word splitting and globbing wanted
FILES=(${TESTS:-tests/test_rtde_*.py tests/test_hardware_*.py tests/test_ur_sim_*.py})
HOG_SESSION=own OUT=${OUT:-/tmp/hardware_tests_under_load} \
    exec benchmarks/suite_under_load.sh "$N" "$HOGS" -- -n "${WORKERS:-0}" "${FILES[@]}" "$@"
