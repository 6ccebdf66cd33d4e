"""The operator interface end to end on the server side: Check, Learn, Reproduce, Record; lfdia gui."""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lfdia_drake.common.errors import GuidanceError
from lfdia_drake.guidance.operator import Phase
from lfdia_drake.robot.scenario import load_builtin_scenario

from .gui_fixtures import HandMap, free_port, guarded_meshcat

DEMO = Path(__file__).resolve().parents[1] / "lfdia_drake" / "data" / "demonstrations" / "pick_and_place.csv"


@pytest.fixture(scope="module")
def served():
    """``(meshcat, front, controls)`` as `lfdia gui` runs them: Meshcat behind the GUI's front."""
    with guarded_meshcat("127.0.0.33") as served:
        yield served


@pytest.fixture(scope="module")
def meshcat(served):
    """The guarded controls the app gets (its clicks and slider values come from the front)."""
    return served[2]


X_LIMIT = 0.5  # the hand-made map is reproducible pointing down for x <= 0.5 m


def make_app(meshcat, data_root, source, *, scenario_name: str = "chapter3_wall", **options):
    import dataclasses

    from lfdia_drake.apps.gui.app import GuiApp
    from lfdia_drake.robot.scenario import TaskSpace

    meshcat.Delete()
    meshcat.DeleteAddedControls()
    # a task space over the demonstration's bench area (pick_and_place.csv), tool pointing down
    space = TaskSpace(lower=[0.2, -0.35, 0.0], upper=[0.7, 0.15, 0.3], step=0.05, orientations=[np.array([0.0, 1, 0, 0])])
    scenario = dataclasses.replace(load_builtin_scenario(scenario_name), task_space=space)
    hand = HandMap(space, lambda p, z: np.where(p[:, 0] > X_LIMIT + 1e-9, 3, 0))
    return GuiApp(meshcat, scenario=scenario, hap_map=hand, source=source, data_root=data_root, show_scene=False,
                  **options)


def test_check_finds_a_recording_then_learn_and_reproduce(meshcat, tmp_path):
    from lfdia_drake.demonstration import read_demonstration
    from lfdia_drake.guidance.poses import Playback
    from lfdia_drake.mtm.task import load_task

    app = make_app(meshcat, tmp_path, Playback(read_demonstration(DEMO)))
    (tmp_path / "series_1" / "task_1").mkdir(parents=True)
    shutil.copy(DEMO, tmp_path / "series_1" / "task_1" / "demonstration.csv")
    app.step()
    with pytest.raises(GuidanceError, match="'learn' is not enabled"):
        app.press("learn")
    app.press("check")
    assert app.state.has_recording and not app.state.has_task
    app.handle(("cycle", "accuracy"))
    assert app.state.accuracy == "high"
    app.press("learn")
    task = load_task(app.folder.task)
    assert app.state.has_task and len(task.skills) == 6, app.state.message
    assert {"check", "relocate", "reproduce"} <= app.state.enabled()
    assert any(p.suffix == ".png" for p in app.folder.folder.iterdir())  # Fig. 6.5 / 6.6 views
    assert meshcat.HasPath("/guidance/views/2_learned")  # Fig. 6.4 to 6.6 as images in the page
    # Relocate (Fig. 6.7): move the workpiece 0.1 m in -x with its slider, Done saves it
    app.press("relocate")
    assert app.state.enabled() == {"done"}
    assert "Recommended places" in app.state.message and meshcat.HasPath("/guidance/recommended/workpiece")
    from lfdia_drake.apps.gui.relocate import object_motion
    from lfdia_drake.guidance.placements import in_r_star

    from lfdia_drake.common import rotations as rot

    p_OT, q_OT = object_motion(read_demonstration(DEMO), task, "workpiece")
    p_OT, q_OT = p_OT[::5], q_OT[::5]  # the samples the search scores
    good = app.recommendations["workpiece"]
    assert len(p_OT) > 0 and len(good) > 0
    for c in good[:5]:  # each recommended pose keeps the grasp in R*; the map has no R* at x > X_LIMIT
        q_WT = rot.multiply(np.broadcast_to(c.quaternion, q_OT.shape), q_OT)
        p_WT = c.position + p_OT @ rot.to_rotation_matrix(c.quaternion).T
        assert in_r_star(app.voxels, p_WT, q_WT, similarity=app.view.rule.similarity).all()
        assert np.all(p_WT[:, 0] <= X_LIMIT + 0.025)  # within the last voxel's half step
    x0 = task.objects["workpiece"][0][0]
    meshcat.SetSliderValue("workpiece x", x0 - 0.1)
    app.step()
    np.testing.assert_allclose(app.view.last_pose[0][:2], [x0 - 0.1, task.objects["workpiece"][0][1]], atol=1e-3)
    app.press("done")
    from lfdia_drake.guidance.relocation_file import load_relocation

    placed = load_relocation(app.folder.relocation)
    assert placed["workpiece"][0][0] == pytest.approx(x0 - 0.1, abs=1e-3)
    assert "workpiece x" not in meshcat.GetSliderNames()  # the relocation sliders are gone after Done
    app.handle(("cycle", "backend"))
    app.press("reproduce")
    assert "no UR controller address" in app.state.message and "--robot-ip" in app.state.message
    app.handle(("cycle", "backend"))
    app.press("reproduce")
    assert app.state.message.startswith("Reproduced (testing, simulation)"), app.state.message
    import json

    report = json.loads((app.folder.folder / "reproduction_testing" / "report.json").read_text())
    assert report["relocation"]["workpiece"]["p_m"][0] == pytest.approx(x0 - 0.1, abs=1e-3), report["relocation"]
    # the closed-loop Diagram ran it on the simulated UR5e and verified it; the page says which
    v = report["verification"]
    assert report["closed_loop"]["status"] in ("done", "halted") and isinstance(v["accepted"], bool)
    assert ("closed loop verified" if v["accepted"] else "REFUSED") in app.state.message
    assert meshcat.HasPath("/guidance/paths/reproduced") and meshcat.HasPath("/guidance/views/0_task_time")


def test_record_from_a_playback_source_writes_every_frame(meshcat, tmp_path):
    from lfdia_drake.demonstration import read_demonstration
    from lfdia_drake.guidance.poses import Playback

    playback = Playback(read_demonstration(DEMO), speed=8.0, loop=False)
    app = make_app(meshcat, tmp_path, playback)
    app.step(0.0)
    app.press("check")
    app.press("record")
    for k in range(1, 41):
        app.step(0.05 * k)
    app.press("stop")
    assert app.state.phase is Phase.READY and app.state.enabled() == {"check", "learn"}
    rec = read_demonstration(app.folder.demonstration)
    assert len(rec.t) == 40 and set(rec.bodies) == {"device", "workpiece", "assembly_point"}
    np.testing.assert_allclose(rec.t, 0.05 * np.arange(1, 41), atol=1e-12)  # Record pressed at t = 0
    for k in (0, 20, 39):
        np.testing.assert_allclose(rec.bodies["device"].positions[k], playback.pose(0.05 * (k + 1))[0], atol=1e-8)
    assert rec.gripper is not None
    assert (app.folder.folder / "recorded_series.png").is_file(), app.state.message  # Fig. 6.4 view


def test_lfdia_gui_prints_the_url_and_stops(tmp_path):
    import re

    port = free_port("127.0.0.34")
    out = subprocess.run([sys.executable, "-m", "lfdia_drake.cli", "gui", "--scenario", "chapter3_wall", "--host",
                          "127.0.0.34", "--port", str(port), "--duration", "1.5", "--data", str(tmp_path)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    # the front's URL with this start's token (secrets.token_urlsafe(24): 32 URL-safe characters)
    assert re.search(rf"LfD-IA interface: http://127\.0\.0\.34:{port}/\?token=[A-Za-z0-9_-]{{32}}$", out.stdout, re.M), out.stdout
    assert "Meshcat listening" not in out.stderr  # Meshcat's own page (controls ignored) is not advertised
    bad = subprocess.run([sys.executable, "-m", "lfdia_drake.cli", "gui", "--scenario", "chapter3_wall", "--source",
                          "webcam"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "--source 'webcam'" in bad.stderr


def test_tracker_bridge_over_lcm_moves_a_dynamic_object_and_redraws(meshcat, tmp_path):
    """A loopback LCM publisher plays the tracker: device and weld box poses reach the view and the map."""
    import dataclasses
    import time

    from pydrake.lcm import DrakeLcm

    from lfdia_drake.apps.gui.app import GuiApp
    from lfdia_drake.apps.gui.sources import LcmSource, encode_tracker_message
    from lfdia_drake.guidance.poses import DOWN
    from lfdia_drake.robot.scenario import DynamicObject

    url = "udpm://239.255.76.67:7495?ttl=0"
    meshcat.Delete()
    meshcat.DeleteAddedControls()
    box = DynamicObject(name="weld_box", shape="box", size=[0.1, 0.1, 0.1], position=[0.0, 0.0, -1.0], enabled=False)
    scenario = dataclasses.replace(load_builtin_scenario("chapter3_wall"), dynamic_objects=[box])
    hand = HandMap(scenario.task_space, lambda p, z: np.zeros(len(p), int))  # all of it reproducible
    source = LcmSource("LFDIA_GUI_TEST", url=url, fallback=(np.array([0.0, -0.55, 0.5]), DOWN))
    app = GuiApp(meshcat, scenario=scenario, hap_map=hand, source=source, data_root=tmp_path, show_scene=False)
    pub = DrakeLcm(url)
    app.step()
    assert app.view.last.active.size == 0
    deadline = time.monotonic() + 20
    while app.view.last.active.size == 0:
        assert time.monotonic() < deadline, "the tracked weld box never made voxels red"
        pub.Publish("LFDIA_GUI_TEST", encode_tracker_message(
            {"device": ([-0.25, -0.45, 0.5], DOWN), "weld_box": ([-0.25, -0.45, 0.2], [1.0, 0, 0, 0])}))
        time.sleep(0.05)
        app.step()
    np.testing.assert_allclose(app.view.last_pose[0], [-0.25, -0.45, 0.5], atol=1e-6)
    assert hand.objects["weld_box"].position == pytest.approx([-0.25, -0.45, 0.2], abs=1e-6)
    red = app.voxels.centres[app.view.last.active]
    assert np.all(np.linalg.norm(red - [-0.25, -0.45, 0.2], axis=1) <= 0.5 * np.linalg.norm(box.size) + 0.05 + 1e-6)
    app.close()


@pytest.mark.timeout(720)
def test_lfdia_gui_stops_cleanly_on_ctrl_c(tmp_path):
    """Ctrl-C (SIGINT) ends ``lfdia gui`` with 130 and its one line. Its output is drained all along (an
    undrained pipe that fills blocks a process's writes, and its exit's flush); the start (a HAP map built
    first) may take minutes on a loaded machine, so it is waited for generously, and a process still alive
    90 s after the SIGINT is made to dump its threads' stacks (faulthandler on SIGABRT) for the failure."""
    import signal
    import threading
    import time

    proc = subprocess.Popen([sys.executable, "-X", "faulthandler", "-m", "lfdia_drake.cli", "gui", "--scenario",
                             "chapter3_wall", "--host", "127.0.0.35", "--port", str(free_port("127.0.0.35")),
                             "--data", str(tmp_path)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            # SIGINT's default, as a terminal starts a command: a suite started in the background
                            # of a shell without job control passes SIGINT on ignored, and Python keeps it so
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    out, err, started = [], [], threading.Event()

    def drain(stream, lines):
        for line in stream:
            lines.append(line)
            if "LfD-IA interface" in line:
                started.set()

    readers = [threading.Thread(target=drain, args=(stream, lines), daemon=True)
               for stream, lines in ((proc.stdout, out), (proc.stderr, err))]
    for r in readers:
        r.start()
    try:
        deadline = time.monotonic() + 480  # the map of chapter3_wall built first: a minute alone, minutes loaded
        while not started.wait(0.5):
            assert time.monotonic() < deadline and proc.poll() is None, ("lfdia gui did not start", "".join(err))
        proc.send_signal(signal.SIGINT)
        try:
            code = proc.wait(timeout=90)  # generous: a loaded 2-core machine
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGABRT)  # -X faulthandler: every thread's stack on stderr, then the end
            proc.wait(timeout=30)
            for r in readers:
                r.join(10)
            pytest.fail("lfdia gui still alive 90 s after SIGINT; its stacks:\n" + "".join(err)[-8000:])
        for r in readers:
            r.join(10)
        assert code == 130 and "lfdia gui: interrupted" in "".join(err), "".join(err)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)


def test_hardware_reproduce_moves_the_stand_in_arm_only_after_a_second_press(served, meshcat, tmp_path):
    """Hardware backend (Fig. 6.1): the first press simulates and verifies, the second moves the arm over RTDE.

    The second press comes over websockets, as from a page: straight to Meshcat's own port (any local
    process) it arms nothing; through the front with the session's token and Origin it moves the arm.
    """
    import json

    pytest.importorskip("rtde_control")
    from lfdia_drake.demonstration import read_demonstration
    from lfdia_drake.diagrams.hardware_station import RtdeStationConfig
    from lfdia_drake.guidance.poses import Playback
    from lfdia_drake.apps.example_job import BLOCK_GAINS, SCENARIO
    import msgpack
    import websocket

    from tests.ur_sim_fixtures import sim_state, sim_targets, ur_sim, wait_until

    # the demonstration's own cell, with the block's field (as `lfdia gui --gains`)
    app = make_app(meshcat, tmp_path, Playback(read_demonstration(DEMO)), scenario_name=SCENARIO, gains=BLOCK_GAINS)
    (tmp_path / "series_1" / "task_1").mkdir(parents=True)
    shutil.copy(DEMO, tmp_path / "series_1" / "task_1" / "demonstration.csv")
    app.step()
    app.press("check")
    app.press("learn")
    while app.state.reproduction_mode != "industrial":
        app.handle(("cycle", "mode"))
    app.handle(("cycle", "backend"))
    assert app.state.backend == "hardware"
    with ur_sim(SCENARIO) as host:
        app.robot_ip = host
        # a functional run on a shared machine: the watchdogs are tested in test_hardware_station.py
        app.rtde_config = RtdeStationConfig(deadline_s=0.5, stale_s=0.5, controller_watchdog_hz=2.0)
        app.press("reproduce")
        assert "Press Reproduce again to move the UR arm" in app.state.message, app.state.message
        assert sim_targets(host)["count"] == 0  # verified in simulation; nothing sent to the arm yet
        app.handle(("cycle", "accuracy"))  # any other action withdraws the pending confirmation ...
        app.press("reproduce")
        assert "Press Reproduce again" in app.state.message and sim_targets(host)["count"] == 0
        raw, front, _ = served
        bare = websocket.create_connection(raw.ws_url(), timeout=10)  # no page: Meshcat's own websocket
        clicks = raw.GetButtonClicks("Reproduce")
        bare.send_binary(msgpack.packb({"type": "button", "name": "Reproduce"}))
        assert wait_until(lambda: raw.GetButtonClicks("Reproduce") == clicks + 1, 10)  # Meshcat counted it ...
        for _ in range(3):
            app.step()
        bare.close()
        assert sim_targets(host)["count"] == 0 and app.pending_arm_run is not None  # ... the app did not
        page = websocket.create_connection(front.url.replace("http://", "ws://"), timeout=10,
                                           origin=f"http://{front.host}:{front.port}")
        page.send_binary(msgpack.packb({"type": "button", "name": "Reproduce"}))
        # ... and the operator's press right after the verification moves the arm
        assert wait_until(lambda: meshcat.GetButtonClicks("Reproduce") == 1, 10)
        page.close()  # the front idle during the arm run (the watchdogs are widened, not off)
        app.step()
        state, sent = sim_state(host), sim_targets(host)
    assert f"UR arm at {host}: finished" in app.state.message, app.state.message
    report = json.loads((app.folder.folder / "reproduction_industrial" / "report.json").read_text())
    hw = report["hardware"]
    # the arm run's own verification is in the status, as report.json has it
    v = hw["verification"]
    assert ("arm verification: accepted" if v["accepted"] else "arm verification: REFUSED") in app.state.message
    assert all(r in app.state.message for r in v["refused_because"])
    assert hw["stop_reason"] == "finished" and hw["sent"] > 1000 and sent["max_beyond_limits_rad"] == 0.0
    assert hw["max_tool_position_error_m"] < 0.15 and not state["protective_stopped"]


def test_the_arm_status_says_what_the_arm_verification_decided():
    """The status line of an arm run (hand-made hardware sections): accepted, or REFUSED with each reason;
    a deviation from the verified plan with its why."""
    from lfdia_drake.apps.gui.actions import arm_summary

    hw = {"stop_reason": "finished", "ticks": 5000, "max_tool_position_error_m": 0.0042,
          "verification": {"accepted": True, "refused_because": []}}
    assert arm_summary("127.0.0.9", hw) == ("UR arm at 127.0.0.9: finished after 10.0 s, tool within 4.2 mm; "
                                            "arm verification: accepted")
    hw["verification"] = {"accepted": False, "refused_because": ["gripper: planned close at 7.80 s not measured",
                                                                 "workpiece: still held by the gripper at the end"]}
    hw["deviation"] = {"deviated_from_verified_plan": True, "why": "tracked obstacle block moved 60 mm"}
    text = arm_summary("127.0.0.9", hw)
    assert "arm verification: REFUSED: gripper: planned close at 7.80 s not measured; workpiece: still held" in text
    assert text.endswith("deviated from the verified plan: tracked obstacle block moved 60 mm")


def test_a_tracked_fitted_dynamic_object_moves_at_its_fitted_size(meshcat, tmp_path):
    """`lfdia gui --scene-from`: the example's block as fitted (a hand-made entry, 11 x 11 x 13 cm) is what
    the tracker moves: the map's dynamic update gets the fitted size at the tracked pose."""
    import dataclasses

    from lfdia_drake.apps.fit_scene_job import scenario_with_fitted_dynamic_objects
    from lfdia_drake.apps.gui.app import GuiApp
    from lfdia_drake.guidance.poses import DOWN
    from lfdia_drake.robot.scenario import TaskSpace

    from .gui_fixtures import FixedSource

    meshcat.Delete()
    meshcat.DeleteAddedControls()
    space = TaskSpace(lower=[0.2, -0.35, 0.0], upper=[0.7, 0.15, 0.3], step=0.05, orientations=[np.array([0.0, 1, 0, 0])])
    hand = dataclasses.replace(load_builtin_scenario("pick_place_example"), task_space=space)
    entry = {"name": "block", "a": 0.055, "b": 0.055, "c": 0.065, "eps1": 0.02, "eps2": 0.02,
             "position": [0.5, -0.045, 0.062]}
    scenario, _ = scenario_with_fitted_dynamic_objects(hand, [entry])
    hap = HandMap(space, lambda p, z: np.zeros(len(p), int))
    source = FixedSource([0.3, -0.2, 0.4], DOWN, objects={"block": (np.array([0.45, 0.0, 0.062]),
                                                                    np.array([1.0, 0.0, 0.0, 0.0]))})
    app = GuiApp(meshcat, scenario=scenario, hap_map=hap, source=source, data_root=tmp_path, show_scene=False,
                 background_updates=False)
    app.step()
    moved = hap.objects["block"]
    assert moved.size == pytest.approx([0.11, 0.11, 0.13]) and moved.position == pytest.approx([0.45, 0.0, 0.062])
    app.close()
