"""``lfdia reproduce --backend rtde`` against ``lfdia ur-sim`` simulating the dice: the example task ends with the
dice in the jig, judged from the stand-in's own plant (issue 11); the arm run's own verification, the checks
before the simulation, SIGTERM mid-run (issue 20)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from lfdia_drake.apps.example_job import BLOCK_GAINS, SCENARIO, relocation_of
from lfdia_drake.cli import main
from lfdia_drake.data import example_path
from lfdia_drake.mtm.task import load_task, yaw_of
from tests.ur_sim_fixtures import (LIFTED_BLOCK, clearance_covered, random_loopback, sim_state, ur_sim,
                                   wait_until)

pytest.importorskip("rtde_control")


def _xyz_yaw(pose) -> str:
    p, q = pose
    return ",".join(f"{v:.5f}" for v in (*p, np.degrees(yaw_of(q))))


@pytest.fixture(scope="module")
def learned(tmp_path_factory):
    """``(task file, relocation arguments, gains file)`` of the README's example task."""
    tmp = tmp_path_factory.mktemp("learned")
    task_file = tmp / "task.json"
    assert main(["learn", str(example_path("pick_and_place.csv")), "--out", str(task_file)]) == 0
    reloc = relocation_of(load_task(task_file))
    moved = ["--workpiece", _xyz_yaw(reloc.workpiece), "--assembly-point", _xyz_yaw(reloc.assembly_point)]
    gains = tmp / "gains.yaml"
    gains.write_text(yaml.safe_dump(BLOCK_GAINS))
    return task_file, moved, gains


#: a functional run on a shared 2-core machine: the watchdogs are tested in test_hardware_station.py, the arm
#: verification's limits in test_hardware_verification.py. Widened here: the loop's deadline and the stale clock,
#: the controller's watchdog to its slowest, 0.5 Hz (2 Hz stopped a run at a load of 9: a 0.5 s gap), the
#: missed-tick fraction (a starved loop runs late all along: 96 % of its ticks
#: were late at a load of 7) and the tracking errors (4 to 9 cm at worst were seen at load 8; 10 deg and a joint
#: 0.19 rad from the one streamed at load 10); the gripper events and the stand-in's dice are judged with their
#: default tolerances.
TOLERANT = ["--loop-deadline-s", "2", "--stale-s", "2", "--controller-watchdog-hz", "0.5",
            "--arm-max-missed-ticks", "1", "--arm-max-tool-error-m", "0.15", "--arm-max-tool-error-rad", "0.5",
            "--arm-max-joint-error-rad", "0.5"]


class _Terminal:
    """A stdin that says it is a terminal (input() itself is replaced)."""

    def isatty(self):
        return True


@pytest.mark.timeout(400)  # about 30 s of real-time arm motion after the simulated run
def test_reproduce_on_the_stand_in_puts_the_dice_in_the_jig(tmp_path, capsys, monkeypatch, learned):
    task_file, moved, gains = learned
    reloc = relocation_of(load_task(task_file))
    out = tmp_path / "run"
    cores = os.sched_getaffinity(0)
    own_core = ["--loop-cpu", str(max(cores))] if len(cores) > 1 else []  # the 2 ms loop on a core of its own
    asked = []

    def answer(prompt):  # the operator answers once the summary and the verification were shown
        asked.append((capsys.readouterr().out, prompt))
        return "y"

    monkeypatch.setattr(sys, "stdin", _Terminal())
    monkeypatch.setattr("builtins.input", answer)
    with ur_sim(SCENARIO, extra=["--task", str(task_file), *moved]) as host:
        before = sim_state(host)["workpiece"]
        code = main(["reproduce", str(task_file), "--scenario", SCENARIO, "--out", str(out), *moved,
                     "--gains", str(gains), "--no-replay", "--demo", str(example_path("pick_and_place.csv")),
                     "--backend", "rtde", "--robot-ip", host, *TOLERANT, *own_core])
        after = sim_state(host)
    report = json.loads((out / "report.json").read_text())
    hw = report["hardware"]
    assert code == 0 and hw["stop_reason"] == "finished", (hw, after["events"])
    assert "finished after" in capsys.readouterr().out
    # issue 24: asked once, after the skill table and the verification it is about, on a line of its own
    [(shown, prompt)] = asked
    assert "skill " in shown and shown.rstrip("\n").endswith(f"wrote {out}/ (report.json, task_time.png, "
                                                               "trajectory.csv)")
    assert "verification: accepted" in shown and shown.endswith("\n") and host in prompt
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
    assert report["verification"]["accepted"] and report["complete"] and hw["max_tool_position_error_m"] < 0.15
    # the arm run's own verification: the gripper closed and opened when the streamed signal did, and the
    # stand-in's dice (read from it, not from the client) is where the stand-in's state says
    assert hw["controller"]["stand_in"] and hw["controller"]["robot_mode"] == "RUNNING"  # probed first
    av = hw["verification"]
    assert av["accepted"] and av["refused_because"] == []
    assert [e["event"] for e in av["gripper"]["measured"]] == ["close", "open"] == \
        [e["event"] for e in av["gripper"]["planned"]]
    assert av["workpiece"]["observed"] and av["workpiece"]["in_jig_error_m"] == pytest.approx(
        wp["workpiece_in_jig_error_m"], abs=1e-4)
    assert av["missed_tick_fraction"] == pytest.approx(hw["missed_ticks"] / hw["ticks"])
    # how the loop was timed: the 500 Hz sender in a process of its own, on its own core, sleeping between sends
    assert hw["timing"]["sender"] == "process" and hw["timing"]["period_s"] == 0.002
    if own_core:
        assert hw["timing"]["cpu"] == max(cores)
    # real-time by default where the system allows it (then no spin before a slot), else the 300 us spin
    from tests.test_hardware_realtime import _may_use_fifo

    assert hw["timing"]["realtime_priority"] == 90 and hw["timing"]["realtime_applied"] == _may_use_fifo()
    assert hw["timing"]["spin_s"] == (0.0 if hw["timing"]["realtime_applied"] else 0.0003)
    # the stand-in's own account of this run's control script: it served every cycle of it
    ct = av["controller_timing"]
    assert ct is not None and ct["cycles"] * 0.002 >= 0.9 * hw["duration_s"] and ct["late_cycles"] <= ct["cycles"]
    # --demo: each skill's deviation from the demonstration; the final reach does not return to the dice
    final = report["skills"][-1]["deviation"]
    assert all(s["deviation"]["max_m"] > 0 for s in report["skills"])
    assert final["reference_object"] == "workpiece_final" and not final["moves_towards_released_object"]


#: the tracked run's functional widening on a loaded machine (as tests/test_rtde_tracked_live.py's): the
#: watchdogs, the tracker's stale time, the sender's starvation and its buffer, the tube before the move; the
#: tool and joint tracking, the gripper and the stand-in's dice are judged with their defaults
TRACKED_TOLERANT = ["--loop-deadline-s", "2", "--stale-s", "2", "--controller-watchdog-hz", "0.5",
                    "--arm-max-missed-ticks", "1", "--track-stale-s", "2", "--arm-starve-s", "2",
                    "--arm-buffer-s", "0.1", "--arm-tube-m", "0.04"]


@pytest.mark.timeout(900)
def test_a_block_the_stand_in_moves_into_the_path_is_avoided_by_the_tracked_cli_run(tmp_path, learned):
    """The README's tracked route, live: ``lfdia ur-sim --move block@10:... --move-from servo
    --publish-tracking lcm:CH`` lifts the block into the verified path 10 s after the first servoJ and
    publishes every tracked pose; ``lfdia reproduce --backend rtde --track lcm:CH`` verifies in simulation
    with the block where the stand-in has it, then runs live, tracking it: the field lifts the dice over the
    block, the stand-in's plant (sampled every 50 ms of its clock all along) says nothing touched, the dice
    ends in the jig, and the report says the run left the verified plan because the block moved."""
    import random

    task_file, moved, gains = learned
    url, channel = f"udpm://239.255.76.67:{random.randint(20000, 60000)}?ttl=0", f"LFDIA_TRACKER_{os.getpid()}"
    lifted = ",".join(map(str, LIFTED_BLOCK))
    out = tmp_path / "tracked"
    stand_in = ["--task", str(task_file), *moved, "--move", f"block@10:{lifted}", "--move-from", "servo",
                "--publish-tracking", f"lcm:{channel}", "--lcm-url", url]
    with ur_sim(SCENARIO, extra=stand_in, own_session=True) as host:  # the README's second shell
        code = main([*_reproduce_args(learned, out, host), "--yes", "--track", f"lcm:{channel}", "--lcm-url", url,
                     *TRACKED_TOLERANT])
        state = sim_state(host)
    hw = json.loads((out / "report.json").read_text())["hardware"]
    assert code == 0 and hw["stop_reason"] == "finished", (hw["stop_reason"], hw["detail"],
                                                            hw["verification"]["refused_because"])
    # the stand-in moved its plant's block into the path and published it; nothing touched, all along
    assert state["obstacle_geometry"]["block"]["p"] == pytest.approx(list(LIFTED_BLOCK), abs=1e-6)
    assert state["tracking_published"] > 100 and not state["protective_stopped"]
    c = state["clearance"]
    assert c["min_arm_m"] > 0.0 and c["min_carried_m"] > 0.0 and clearance_covered(state) == [], c
    wp = state["workpiece"]
    assert wp["workpiece_in_jig_error_m"] < 5e-3 and not wp["grasped"]
    v = hw["verification"]
    assert v["accepted"] and v["clearance"]["against"] == "tracked poses" and v["clearance"]["min_clearance_m"] > 0
    d = hw["deviation"]
    assert d["deviated_from_verified_plan"] and [m["name"] for m in d["moved"]] == ["block"], d
    assert d["moved"][0]["kind"] == "obstacle" and "block moved" in d["why"] and "suspended" in d["tube_check"]
    assert d["moved"][0]["max_distance_m"] == pytest.approx(
        np.linalg.norm(np.subtract(LIFTED_BLOCK, (0.5, -0.045, 0.06))), abs=2e-3)
    assert d["max_distance_from_verified_path_after_move_m"] > 0.02  # the dice went over the block


def _reproduce_args(learned, out, host):
    task_file, moved, gains = learned
    return ["reproduce", str(task_file), "--scenario", SCENARIO, "--out", str(out), *moved, "--gains", str(gains),
            "--no-replay", "--backend", "rtde", "--robot-ip", host]


def test_no_terminal_and_no_yes_or_no_arm_are_refused_before_the_simulation(tmp_path, capsys, monkeypatch,
                                                                            learned):
    """Both are found before the 30 s simulation: exit 2, nothing written."""
    monkeypatch.setattr(sys, "stdin", open(os.devnull))  # not a terminal
    out = tmp_path / "run"
    assert main(_reproduce_args(learned, out, random_loopback())) == 2
    assert "no terminal to confirm" in capsys.readouterr().err and not out.exists()
    host = random_loopback()  # nobody listens there: the probe fails at once
    assert main([*_reproduce_args(learned, out, host), "--yes"]) == 2
    err = capsys.readouterr().err
    assert f"--robot-ip {host}: RTDE at {host}:30004: cannot connect" in err and not out.exists()
    assert "closed loop" not in capsys.readouterr().out


def _wait_for(predicate, timeout_s, proc):
    """Poll ``predicate`` until true; fail if ``proc`` ended first or the time is up."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert proc.poll() is None, "lfdia reproduce ended before the arm moved"
        if predicate():
            return
        time.sleep(0.2)
    raise AssertionError(f"not within {timeout_s} s")


@pytest.mark.timeout(400)  # the simulated run (about a minute under load), then a few seconds on the arm
def test_sigterm_mid_run_stops_the_arm_and_writes_the_report(tmp_path, learned):
    out = tmp_path / "run"
    with ur_sim(SCENARIO) as host:
        with open(tmp_path / "stdout", "w") as stdout, open(tmp_path / "stderr", "w") as stderr:
            proc = subprocess.Popen([sys.executable, "-m", "lfdia_drake.cli", *_reproduce_args(learned, out, host),
                                     "--yes", *TOLERANT], stdin=subprocess.DEVNULL, stdout=stdout, stderr=stderr,
                                    cwd=Path(__file__).parents[1])
            try:
                armed = (lambda: any("RTDE watchdog set" in text for _, text in sim_state(host)["events"]))
                _wait_for(armed, 300, proc)  # moveJ done, the station streams
                _wait_for(lambda: max(abs(v) for v in sim_state(host)["qd"]) > 1e-3, 30, proc)  # the arm moves
                proc.send_signal(signal.SIGTERM)
                code = proc.wait(60)
            finally:
                if proc.poll() is None:
                    proc.kill()
                    proc.wait(10)
        # the stand-in logs the client's servoStop (sent by the sender process before it stops the script)
        assert wait_until(lambda: any(t.startswith("servoStop") for _, t in sim_state(host)["events"]), 20.0), \
            sim_state(host)["events"]
        events = [text for _, text in sim_state(host)["events"]]
        assert wait_until(lambda: max(abs(v) for v in sim_state(host)["qd"]) < 1e-3, 5.0)  # the arm stops
    err = (tmp_path / "stderr").read_text()
    assert code == 128 + signal.SIGTERM == 143, err[-2000:]
    # the stand-in was stopped by the client's servoStop (a latched stop), before the script was stopped
    stop = next(i for i, text in enumerate(events) if text.startswith("servoStop"))
    assert stop > next(i for i, text in enumerate(events) if "RTDE watchdog set" in text)
    assert not any("watchdog:" in text for text in events[:stop])
    last = err.strip().splitlines()[-1]
    assert last.startswith("lfdia reproduce: terminated by SIGTERM: the arm at") and "servoStop" in last
    report = json.loads((out / "report.json").read_text())
    hw = report["hardware"]
    assert report["verification"]["accepted"] and report["complete"]  # the simulated run is kept
    # (a servoStop the loaded stand-in acknowledged late would add a note to the detail)
    assert hw["stop_reason"] == "interrupted" and hw["detail"].startswith("SIGTERM") and 0 < hw["ticks"] < 14875
    assert not hw["verification"]["accepted"]
    assert hw["verification"]["refused_because"][0].startswith("stopped: interrupted (SIGTERM")


def test_sighup_is_handled_like_ctrl_c_with_exit_129(tmp_path):
    """A command that SIGHUP interrupts ends with 129 and one line, not the default death by signal."""
    # SIGHUP's default, as a terminal's shell starts a command (a suite run under nohup passes SIG_IGN on)
    script = ("import os, signal, sys, time\n"
              "signal.signal(signal.SIGHUP, signal.SIG_DFL)\n"
              "import lfdia_drake.cli.reproduce_commands as rc\n"
              "def command(args):\n"
              "    os.kill(os.getpid(), signal.SIGHUP)\n"
              "    time.sleep(60)\n"
              "rc.cmd_reproduce = command\n"
              "from lfdia_drake.cli import main\n"
              "sys.exit(main(['reproduce', 'task.json', '--scenario', 'x', '--out', 'out']))\n")
    child = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120,
                           cwd=Path(__file__).parents[1])
    assert child.returncode == 128 + signal.SIGHUP == 129, child.stderr[-2000:]
    assert child.stderr.strip().splitlines()[-1] == "lfdia reproduce: terminated by SIGHUP"
