"""The live arm reacting to tracked objects (issue 18, target 3), with the real ur_rtde client against ``lfdia ur-sim``.

The README's example task, verified in simulation with the block where the scenario has it, runs live with a
tracker (``LcmTrackedPoses``) in the arm Diagram. 10 s into the live run the block is lifted into the verified
path (the verified run's dice would pass 2 cm into it):

- moved by a tracker in another process (``tests/lcm_obstacle_publisher.py``), which the stand-in follows
  too (``--obstacles-from``): the coupling's field follows the block, the arm goes over it, and the stand-in's
  plant, which measured the arm's and the carried dice's exact clearance every 50 ms of its clock, says
  nothing touched;
  the dice ends in the jig; report.json says the run deviated from the verified plan, why, and that the tube
  check was suspended;
- moved by the stand-in itself (``--move ... --move-from servo --publish-tracking``) onto the jig, the goal:
  there is no way around, and the arm ends in a latched stop (servoStop) with nothing touched;
- a tracker that goes silent stops the arm (tracker stale, servoStop).

Nothing is asserted at a wall-clock edge; the runs are bounded by their timeouts. Each stand-in has its own
loopback address (tests/ur_sim_fixtures.py) and each test its own LCM port (ttl=0: this host only). The
stand-in runs in a session of its own, as the README's second shell has it (and a controller its own
machine): with autogroup scheduling the test's load does not starve the simulated arm's clock.
"""

from __future__ import annotations

import dataclasses
import json
import random
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest

rtde = pytest.importorskip("rtde_control")

from lfdia_drake.apps.example_job import SCENARIO, verified_example  # noqa: E402
from lfdia_drake.apps.reproduce_job import make_tracker, play_on_arm  # noqa: E402
from lfdia_drake.diagrams.hardware_station import RtdeStationConfig  # noqa: E402
from lfdia_drake.diagrams.hardware_verification import ArmAcceptance  # noqa: E402
from lfdia_drake.hardware.safety import StopReason  # noqa: E402
from tests.ur_sim_fixtures import LIFTED_BLOCK, clearance_covered, sim_state, ur_sim  # noqa: E402

#: functional runs on a loaded 2-core machine (other test runs and CPU hogs beside them): the controller clock,
#: the loop deadline and the sender's starvation widened, they are tested in test_hardware_station.py and
#: test_rtde_live_loop.py; the tracker's stale time likewise, but in the test of it
TOLERANT = dict(deadline_s=1.0, stale_s=1.0, controller_watchdog_hz=1.0, buffer_delay_s=0.1, starve_s=2.0,
                realtime_priority=90, diagram_priority=40)  # the scheduling `lfdia reproduce --backend rtde` asks for
TRACKER_STALE_S = 2.0
#: the tube before the move: widened too (a stand-in stalled by the load once put the tool 20.9 mm off the
#: verified path before anything moved); the tube exit is test_rtde_live_loop's
TUBE_M = 0.04
#: missed 500 Hz sends are benchmarked (bench_rtde_loop), not judged here; the tool is judged with the default
#: 50 mm against the pose commanded one designed latency before (buffer, ramp, servoJ's lag: 0.21 s here; the
#: lift over the moved block reaches 0.41 m/s, so the same-instant gap is 80 mm in a run that tracks)
ACCEPT = ArmAcceptance(max_missed_tick_fraction=1.0)
LIFTED = LIFTED_BLOCK


@pytest.fixture(scope="module")
def verified(tmp_path_factory):
    ex = verified_example(tmp_path_factory.mktemp("verified"))
    assert ex.result.report["verification"]["accepted"]
    return ex


def _lcm():
    return f"udpm://239.255.76.67:{random.randint(20000, 60000)}?ttl=0", f"TRACK_{random.randint(0, 10**6)}"


def _with_tracker(ex, channel, url, *, stale_s=TRACKER_STALE_S):
    """The verified reproduction with a live tracker on ``channel`` for its arm run."""
    res = ex.result
    live = dict(res.live, tracker=lambda: make_tracker(res.plan, ex.task, ex.relocation, channel=channel, url=url,
                                                       stale_s=stale_s))
    return dataclasses.replace(res, live=live)


def _out(ex, tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    shutil.copy(ex.task_path.parent / "report.json", out / "report.json")
    return out


def _block(ex):
    o = next(o for o in ex.scenario.dynamic_objects if o.name == "block")
    return np.asarray(o.position, float)


def test_verification_is_against_the_tracked_poses_of_the_time(verified):
    """clearance_along with a tracked block put onto the tool at one sample: that sample is the minimum, in
    penetration; against the scenario's poses the same joints are clear, and the model is left as it was."""
    from lfdia_drake.diagrams.verification import clearance_along

    ex = verified
    q = ex.result.run.q[::100]
    plain = clearance_along(ex.model, ex.result.plan, q, stride=1)
    assert plain["against"] == "scenario poses" and plain["min_clearance_m"] > 0.0
    j = len(q) // 2
    poses = np.tile(np.r_[_block(ex), 1.0, 0.0, 0.0, 0.0], (len(q), 1))
    poses[j, :3] = ex.model.kinematics.fk(q[j], "tcp").translation()  # the block's centre on the TCP
    moved = clearance_along(ex.model, ex.result.plan, q, stride=1, tracked={"block": poses})
    assert moved["against"] == "tracked poses" and moved["at"] == j and moved["min_clearance_m"] < 0.0
    again = clearance_along(ex.model, ex.result.plan, q, stride=1)
    assert again["min_clearance_m"] == pytest.approx(plain["min_clearance_m"], abs=1e-9)


@pytest.mark.timeout(480)
def test_an_obstacle_moved_by_a_tracker_in_another_process_is_avoided(verified, tmp_path):
    ex = verified
    url, channel = _lcm()
    start = _block(ex)
    extra = [*ex.stand_in, "--obstacles-from", f"lcm:{channel}", "--lcm-url", url]
    with ur_sim(SCENARIO, extra=extra, own_session=True) as host:
        publisher = subprocess.Popen(
            [sys.executable, "-m", "tests.lcm_obstacle_publisher", "--host", host, "--url", url, "--channel",
             channel, "--name", "block", "--from", ",".join(map(str, start)), "--to", ",".join(map(str, LIFTED)),
             "--at", "10"])
        try:
            hardware, _ = play_on_arm(_with_tracker(ex, channel, url), ex.scenario, _out(ex, tmp_path),
                                      robot_ip=host, confirmed=True, rtde_config=RtdeStationConfig(**TOLERANT),
                                      acceptance=ACCEPT, tube_m=TUBE_M)
            state = sim_state(host)
        finally:
            publisher.kill()
            publisher.wait(10)
    report = json.loads((tmp_path / "run" / "report.json").read_text())["hardware"]
    assert hardware["stop_reason"] == "finished", (hardware["detail"], hardware["monitor"])
    # the stand-in's plant had the block where the other process said: lifted, and nothing touched it
    assert state["obstacle_geometry"]["block"]["p"] == pytest.approx(list(LIFTED), abs=1e-6)
    assert state["tracking_followed"] > 100 and not state["protective_stopped"]
    c = state["clearance"]
    assert c["min_arm_m"] > 0.0 and c["min_carried_m"] > 0.0, c
    # throughout: sampled from the first servoJ to the end (the move and the way round it included), never more
    # than 100 ms of the stand-in's clock apart, however loaded the machine (the count follows the run's length)
    assert clearance_covered(state) == [], c
    # the dice in the jig, as the stand-in's plant has it
    wp = state["workpiece"]
    assert wp["workpiece_in_jig_error_m"] < 5e-3 and not wp["grasped"]
    v = report["verification"]
    assert v["accepted"], v["refused_because"]
    assert v["clearance"]["against"] == "tracked poses" and v["clearance"]["min_clearance_m"] > 0.0
    d = report["deviation"]
    assert d["deviated_from_verified_plan"] and [m["name"] for m in d["moved"]] == ["block"]
    # moved 10 s into the run on the tracker's (wall) clock, after the start on the Diagram's: that clock is the
    # playback's, which pauses for a late Diagram (at a load of 10 the move came at 1.34 s of it), so the two
    # are compared with the pauses added back, not directly
    moved_at = d["moved"][0]["t_s"]
    assert d["moved"][0]["kind"] == "obstacle" and moved_at > 0.5 and moved_at + hardware["paused_s"] > 5.0
    assert d["moved"][0]["max_distance_m"] == pytest.approx(np.linalg.norm(np.subtract(LIFTED, start)), abs=2e-3)
    assert "suspended" in d["tube_check"] and d["tube_suspended_at_s"] == moved_at and d["clearance_checks"] > 0
    assert d["min_predicted_clearance_m"] > 0.0 and "block moved" in d["why"]
    # the live path left the verified one: the field lifted the dice over the lifted block
    assert d["max_distance_from_verified_path_after_move_m"] > 0.02


@pytest.mark.timeout(480)
def test_an_obstacle_moved_onto_the_goal_ends_in_a_latched_stop_before_contact(verified, tmp_path):
    ex = verified
    url, channel = _lcm()
    p_A = np.asarray(ex.relocation.assembly_point[0], float)
    onto = p_A + np.array([0.0, 0.0, 0.07])  # the block standing on the jig, over the dice's place
    extra = [*ex.stand_in, "--move", "block@10:" + ",".join(f"{v:.4f}" for v in onto), "--move-from", "servo",
             "--publish-tracking", f"lcm:{channel}", "--lcm-url", url]
    with ur_sim(SCENARIO, extra=extra, own_session=True) as host:
        hardware, _ = play_on_arm(_with_tracker(ex, channel, url), ex.scenario, _out(ex, tmp_path), robot_ip=host,
                                  confirmed=True, rtde_config=RtdeStationConfig(**TOLERANT), acceptance=ACCEPT,
                                  tube_m=TUBE_M)
        time.sleep(0.5)
        state = sim_state(host)
    assert hardware["stop_reason"] in (StopReason.CLEARANCE.value, StopReason.CONTROL_HALTED.value,
                                       StopReason.GOAL_UNREACHED.value), \
        (hardware["stop_reason"], hardware["detail"])
    assert any("servoStop" in e[1] for e in state["events"])  # the client's latched stop
    assert not state["protective_stopped"] and max(abs(v) for v in state["qd"]) < 1e-3  # at rest, no collision
    c = state["clearance"]
    assert c["min_arm_m"] > 0.0 and c["min_carried_m"] > 0.0, c
    assert not hardware["verification"]["accepted"]
    assert hardware["deviation"]["deviated_from_verified_plan"]
    assert hardware["deviation"]["moved"][0]["name"] == "block"


@pytest.mark.timeout(480)
def test_a_tracker_that_goes_silent_stops_the_arm(verified, tmp_path):
    ex = verified
    url, channel = _lcm()
    start = _block(ex)
    with ur_sim(SCENARIO, extra=ex.stand_in, own_session=True) as host:
        publisher = subprocess.Popen(
            [sys.executable, "-m", "tests.lcm_obstacle_publisher", "--host", host, "--url", url, "--channel",
             channel, "--name", "block", "--from", ",".join(map(str, start)), "--to", ",".join(map(str, start)),
             "--quit-after", "3"])
        try:
            hardware, _ = play_on_arm(_with_tracker(ex, channel, url, stale_s=0.5), ex.scenario,
                                      _out(ex, tmp_path), robot_ip=host, confirmed=True,
                                      rtde_config=RtdeStationConfig(**TOLERANT), acceptance=ACCEPT, tube_m=TUBE_M)
            time.sleep(0.5)
            state = sim_state(host)
            publisher_quit = publisher.poll()  # it exits only by --quit-after: it did go silent
        finally:
            publisher.kill()
            publisher.wait(10)
    assert hardware["stop_reason"] == StopReason.TRACKER_STALE.value, (hardware["stop_reason"], hardware["detail"])
    assert "tracker stale" in hardware["detail"]
    # never before the tracker went silent: it had heard the publisher, which then quit. (The Diagram's clock
    # and the publisher's run clock, counted from the stand-in's first servoJ, are not one clock: under load
    # they drift apart by most of a second, so the stop time is not compared with the 3 s.)
    assert "last message" in hardware["detail"], hardware["detail"]
    assert publisher_quit == 0
    assert any("servoStop" in e[1] for e in state["events"]) and max(abs(v) for v in state["qd"]) < 1e-3
    assert hardware["monitor"]["tracker"]["messages"] > 10
