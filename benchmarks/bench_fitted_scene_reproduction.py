"""The example task reproduced with the fitted scene against the hand-written one (issue 22, item 3).

Fits the `pick_place_example` cell from 4 virtual depth cameras (1 mm
noise, 5 % flying pixels), then runs the README's `lfdia reproduce` line
(collaborative mode, the shipped gains, the workpiece relocated) twice:
with the scenario's hand-written block superquadric and with
`--scene-from` the fitted one. Verification measures both against the
scenario's true collision geometry (the 10 x 10 x 12 cm box), so the
whole-arm clearance and where the dice landed compare directly. Run:
``python benchmarks/bench_fitted_scene_reproduction.py`` (a few minutes).
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def reproduce(task, out, extra) -> tuple:
    from lfdia_drake.cli import main

    t0 = time.perf_counter()
    code = main(["--quiet", "reproduce", str(task), "--scenario", "pick_place_example", "--out", str(out),
                 "--mode", "collaborative", "--gains", str(ROOT / "lfdia_drake/data/gains/pick_place_example.yaml"),
                 "--workpiece", "0.54,-0.20,0.04,30", "--no-replay", *extra])
    return code, json.loads((out / "report.json").read_text())["verification"], time.perf_counter() - t0


def main() -> None:
    from lfdia_drake.cli import main as cli

    print(f"machine: {os.cpu_count()} cores, load {open('/proc/loadavg').read().split()[:3]}")
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        assert cli(["--quiet", "learn", str(ROOT / "lfdia_drake/data/demonstrations/pick_and_place.csv"),
                    "--out", str(d / "task.json")]) == 0
        assert cli(["--quiet", "fit-scene", "--scenario", "pick_place_example", "--out", str(d / "shapes.yaml")]) == 0
        rows = {}
        for name, extra in (("hand-written", []), ("fitted", ["--scene-from", str(d / "shapes.yaml")])):
            rows[name] = reproduce(d / "task.json", d / name, extra)
    print(f"{'scene':<13} {'exit':>4} {'accepted':>8} {'arm clearance mm':>16} {'dice in jig mm':>14} "
          f"{'goal mm':>8} {'wall s':>7}")
    for name, (code, v, wall) in rows.items():
        print(f"{name:<13} {code:>4} {str(v['accepted']):>8} {1e3 * v['min_clearance_m']:>16.2f} "
              f"{1e3 * (v['workpiece_in_jig_error_m'] or float('nan')):>14.2f} "
              f"{1e3 * v['goal_position_error_m']:>8.2f} {wall:>7.1f}")
    hand, fitted = rows["hand-written"][1], rows["fitted"][1]
    print(f"whole-arm clearance, fitted - hand-written: "
          f"{1e3 * (fitted['min_clearance_m'] - hand['min_clearance_m']):+.2f} mm")


if __name__ == "__main__":
    main()
