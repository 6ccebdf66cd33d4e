"""The guidance view on the real HAP map: dynamic objects, reasons, placements (issues 9 and 12)."""

import dataclasses
import threading
import time

import numpy as np
import pytest

from lfdia_drake.robot.scenario import DynamicObject, load_builtin_scenario

from .gui_fixtures import free_port, guarded_meshcat

WELD_BOX = DynamicObject(name="weld_box", shape="box", size=[0.2, 0.2, 0.3], position=[0.0, -0.55, 0.15],
                         enabled=False)


class TrackedBox:
    """Device fixed; the weld box reported by the tracker at ``box_p`` (None: not seen)."""

    def __init__(self, p, q):
        self.p, self.q, self.box_p = np.asarray(p, float), np.asarray(q, float), None

    def pose(self, t):
        return self.p, self.q

    def objects(self, t):
        return {} if self.box_p is None else {"weld_box": (self.box_p, np.array([1.0, 0, 0, 0]))}

    def gripper(self, t):
        return None


@pytest.fixture(scope="module")
def hap_app(tmp_path_factory):
    from lfdia_drake.apps.gui.app import GuiApp
    from lfdia_drake.hap import build_hap_map

    scenario = load_builtin_scenario("chapter3_wall")
    scenario = dataclasses.replace(scenario, dynamic_objects=[WELD_BOX])
    hap_map = build_hap_map(scenario)
    source = TrackedBox([0.0, -0.55, 0.5], [0.0, 1.0, 0.0, 0.0])
    with guarded_meshcat("127.0.0.38") as (_, _, controls):
        app = GuiApp(controls, scenario=scenario, hap_map=hap_map, source=source,
                     data_root=tmp_path_factory.mktemp("hap_gui"), show_scene=False)
        yield app, source
        app.close()


def test_moving_the_weld_box_updates_r_star_in_the_background_and_redraws(hap_app):
    app, source = hap_app
    app.step()
    before_map = np.array(app.map.status)
    before_active = set(app.view.last.active.tolist())
    source.box_p = np.array([0.0, -0.55, 0.15])
    gate, applied = threading.Event(), threading.Event()
    update = app.map.set_dynamic_object

    def held_update(obj):  # the update waits for the test: a frame that waited for it would hang here
        gate.wait(60)
        try:
            return update(obj)
        finally:
            applied.set()

    app.map.set_dynamic_object = held_update
    try:
        app.step()  # submits the update; the frame itself does not wait for it
        assert not applied.is_set() and np.array_equal(app.voxels.status, before_map)
    finally:
        gate.set()
        del app.map.set_dynamic_object
    deadline = time.monotonic() + 60
    while np.array_equal(app.voxels.status, before_map):
        assert time.monotonic() < deadline, "the dynamic update never arrived"
        app.step()
        time.sleep(0.02)
    np.testing.assert_array_equal(app.voxels.status, app.map.status)
    grew = np.flatnonzero((before_map == 0) & (app.map.status != 0))
    assert len(grew) > 0  # poses lost from R* because of the box
    after_active = set(app.view.last.active.tolist())
    assert after_active - before_active  # new red voxels drawn for the device orientation
    # moving it out of the task space gives R* back
    source.box_p = np.array([2.0, 2.0, 0.15])
    deadline = time.monotonic() + 60
    while not np.array_equal(app.voxels.status, before_map):
        assert time.monotonic() < deadline, "R* did not come back after the box left"
        app.step()
        time.sleep(0.02)


def test_entering_a_configuration_change_voxel_names_the_reason(hap_app):
    app, source = hap_app
    from lfdia_drake.guidance.voxels import REASONS, STATUS_CONFIGURATION_CHANGE

    idx = np.flatnonzero(app.map.status == STATUS_CONFIGURATION_CHANGE)
    assert len(idx) > 0, "the Chapter 3 scene has configuration-change poses (Fig. 3.4's green voxels)"
    found = False
    for i in idx:
        source.p, source.q = np.array(app.map.positions[i]), np.array(app.map.quaternions[i])
        app.step()
        if app.view.last.reason == STATUS_CONFIGURATION_CHANGE:
            found = True
            break
    assert found
    from lfdia_drake.apps.gui.panel import text_of

    assert "Why red: " + REASONS[STATUS_CONFIGURATION_CHANGE] in text_of(app.panel.labels())


def test_lfdia_gui_serves_a_saved_hap_map_with_csv_playback(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    from lfdia_drake.hap import build_hap_map

    path = tmp_path / "wall.npz"
    build_hap_map(load_builtin_scenario("chapter3_wall")).save(path)
    demo = Path(__file__).resolve().parents[1] / "lfdia_drake" / "data" / "demonstrations" / "pick_and_place.csv"
    port = free_port("127.0.0.37")
    out = subprocess.run([sys.executable, "-m", "lfdia_drake.cli", "gui", "--scenario", "chapter3_wall", "--map",
                          str(path), "--source", f"csv:{demo}", "--host", "127.0.0.37", "--port", str(port),
                          "--duration", "1.5", "--data", str(tmp_path / "data")], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert f"LfD-IA interface: http://127.0.0.37:{port}/?token=" in out.stdout
    other = subprocess.run([sys.executable, "-m", "lfdia_drake.cli", "gui", "--scenario", "lfdia_validation", "--map",
                            str(path), "--host", "127.0.0.39", "--port", "0", "--duration", "0.5"],
                           capture_output=True, text=True, timeout=120)
    assert other.returncode == 2 and "lfdia gui: error:" in other.stderr  # a map of another scenario is refused


def test_the_map_updater_stops_even_with_its_lock_left_held():
    """A Ctrl-C that lands between a ``with`` statement's acquire and its block (the frame loop polls the
    updater 30 times a second) leaves the updater's lock held: closing it must still end its worker, not
    wait for the lock (the shutdown the Ctrl-C asked for would hang)."""
    from lfdia_drake.apps.gui.dynamic import MapUpdater

    class Map:
        status = np.zeros(3)

        def set_dynamic_object(self, obj):
            return []

    updater = MapUpdater(Map())
    assert updater._lock.acquire(timeout=5)  # as an interrupted `with updater._lock:` leaves it
    closing = threading.Thread(target=updater.close, kwargs={"timeout_s": 30.0}, daemon=True)
    closing.start()
    closing.join(20)  # the worker wakes, sees the stop and ends without the lock
    assert not closing.is_alive() and not updater._thread.is_alive()
