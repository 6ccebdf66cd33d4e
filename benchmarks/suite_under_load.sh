#!/usr/bin/env bash
# The README's test command, N times in a row, each beside HOGS CPU-bound processes (issue 24's target:
# 5 passes in a row beside two hogs; docs/testing.md). Prints pass/fail, wall time, the suite's CPU time
# and the load average for every run, and a summary; exits 1 if any run failed.
#
#   benchmarks/suite_under_load.sh [N=5] [HOGS=2] [-- extra pytest arguments]
#
# PYTHON (default .venv/bin/python) runs the suite; each run's full output goes to
# ${OUT:-/tmp/suite_under_load}/run_K.txt. The hogs are `python3 -c 'while True: pass'`, started before
# each run and ended (by their pids) after it, also on Ctrl-C; with HOG_SESSION=own each in a session of its
# own (setsid: other programs, as benchmarks/bench_rtde_loop.py's hogs; with autogroup scheduling a hog in
# this script's session shares the suite's CPU share instead of competing with it as a program of its own).
set -uo pipefail
cd "$(dirname "$0")/.."

N=${1:-5}
HOGS=${2:-2}
shift $(( $# < 2 ? $# : 2 ))
[ "${1:-}" = "--" ] && shift
PYTHON=${PYTHON:-.venv/bin/python}
OUT=${OUT:-/tmp/suite_under_load}
mkdir -p "$OUT"
# the README's test command: keep in step with README.md and .ci/run
TEST_CMD=("$PYTHON" -m pytest -q -n auto --dist loadgroup)

hog_pids=()
stop_hogs() {
    for pid in "${hog_pids[@]}"; do kill "$pid" 2>/dev/null; wait "$pid" 2>/dev/null; done
    hog_pids=()
}
trap 'stop_hogs; exit 130' INT TERM

failed=0
printf '%-4s %-6s %9s %9s %6s  %s\n' run result wall_s cpu_s load closing_line
for k in $(seq 1 "$N"); do
    for _ in $(seq 1 "$HOGS"); do
        if [ "${HOG_SESSION:-}" = own ]; then
            # the hog calls setsid itself: its pid stays $! (not a group leader here: no job control)
            python3 -c $'import os\ntry:\n    os.setsid()\nexcept OSError:\n    pass\nwhile True:\n    pass' &
        else
            python3 -c 'while True: pass' &
        fi
        hog_pids+=($!)
    done
    log="$OUT/run_$k.txt"
    start=$(date +%s.%N)
    # CPU of the suite and everything it waited for (not the hogs): bash's `times` after the run
    ( "${TEST_CMD[@]}" "$@" > "$log" 2>&1; echo "rc=$?" >> "$log"; times >> "$log" )
    end=$(date +%s.%N)
    load=$(cut -d' ' -f1 /proc/loadavg)
    stop_hogs
    rc=$(grep -o '^rc=[0-9]*' "$log" | tail -1 | cut -d= -f2)
    # `times`' second line: children's user and system time, e.g. "12m3.100s 0m40.200s"
    cpu=$(tail -1 "$log" | awk '{ s = 0; for (i = 1; i <= 2; i++) { split($i, a, "m"); s += a[1] * 60 + a[2] } printf "%.0f", s }')
    closing=$(grep -E '(passed|failed|error)' "$log" | grep -E ' in [0-9.]+s' | tail -1)
    if [ "$rc" = 0 ]; then result=pass; else result=FAIL; failed=$((failed + 1)); fi
    printf '%-4s %-6s %9.0f %9s %6s  %s\n' "$k" "$result" "$(awk -v a="$start" -v b="$end" 'BEGIN { print b - a }')" "$cpu" "$load" "$closing"
done
echo "$((N - failed)) of $N runs passed beside $HOGS CPU-bound processes (logs in $OUT)"
[ "$failed" = 0 ]
