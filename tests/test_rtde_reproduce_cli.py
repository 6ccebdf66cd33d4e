"""``lfdia reproduce --backend rtde`` against ``lfdia ur-sim`` simulating the dice: the example task ends with the
dice in the jig, judged from the stand-in's own plant (issue 11)."""

import json
import os

import numpy as np
import pytest
import yaml

from lfdia_drake.apps.example_job import BLOCK_GAINS, SCENARIO, relocation_of
from lfdia_drake.cli import main
from lfdia_drake.data import example_path
from lfdia_drake.mtm.task import load_task, yaw_of
from tests.ur_sim_fixtures import sim_state, ur_sim

pytest.importorskip("rtde_control")


def _xyz_yaw(pose) -> str:
    p, q = pose
    return ",".join(f"{v:.5f}" for v in (*p, np.degrees(yaw_of(q))))


@pytest.mark.timeout(400)  # about 30 s of real-time arm motion after the simulated run
def test_reproduce_on_the_stand_in_puts_the_dice_in_the_jig(tmp_path, capsys):
    task_file = tmp_path / "task.json"
    assert main(["learn", str(example_path("pick_and_place.csv")), "--out", str(task_file)]) == 0
    reloc = relocation_of(load_task(task_file))
    moved = ["--workpiece", _xyz_yaw(reloc.workpiece), "--assembly-point", _xyz_yaw(reloc.assembly_point)]
    gains = tmp_path / "gains.yaml"
    gains.write_text(yaml.safe_dump(BLOCK_GAINS))
    out = tmp_path / "run"
    cores = os.sched_getaffinity(0)
    own_core = ["--loop-cpu", str(max(cores))] if len(cores) > 1 else []  # the 2 ms loop on a core of its own
    with ur_sim(SCENARIO, extra=["--task", str(task_file), *moved]) as host:
        before = sim_state(host)["workpiece"]
        # a functional run on a shared 2-core machine: the watchdogs are tested in test_hardware_station.py
        code = main(["reproduce", str(task_file), "--scenario", SCENARIO, "--out", str(out), *moved,
                     "--gains", str(gains), "--no-replay", "--demo", str(example_path("pick_and_place.csv")),
                     "--backend", "rtde", "--robot-ip", host, "--yes",
                     "--loop-deadline-s", "0.5", "--stale-s", "0.5", "--controller-watchdog-hz", "2", *own_core])
        after = sim_state(host)
    report = json.loads((out / "report.json").read_text())
    hw = report["hardware"]
    assert code == 0 and hw["stop_reason"] == "finished", (hw, after["events"])
    assert "finished after" in capsys.readouterr().out
    # the stand-in's dice started where the relocation put it, on the bench, not grasped
    assert np.linalg.norm(np.array(before["p"][:2]) - reloc.workpiece[0][:2]) < 1e-3 and not before["grasped"]
    # ... was grasped once and released once through the tool output, and rests in the relocated jig
    assert [e["event"] for e in after["workpiece"]["grasp_events"]] == ["grasp", "release"]
    wp = after["workpiece"]
    assert wp["workpiece_in_jig_error_m"] < 5e-3 and wp["workpiece_in_jig_yaw_error_deg"] < 5.0
    assert wp["workpiece_tilt_deg"] < 2.0 and not wp["grasped"]
    assert np.linalg.norm(np.array(wp["p"]) - before["p"]) > 0.25  # carried, not pushed
    assert not after["protective_stopped"]
    # the simulated run's verification and the arm's measured tracking are both in the report
    assert report["verification"]["accepted"] and hw["max_tool_position_error_m"] < 0.15
    # how the loop was timed: on its own core, busy-waiting the whole period
    if own_core:
        assert hw["timing"]["cpu"] == max(cores) and hw["timing"]["spin_s"] == hw["timing"]["period_s"] == 0.002
    # --demo: each skill's deviation from the demonstration; the final reach does not return to the dice
    final = report["skills"][-1]["deviation"]
    assert all(s["deviation"]["max_m"] > 0 for s in report["skills"])
    assert final["reference_object"] == "workpiece_final" and not final["moves_towards_released_object"]
