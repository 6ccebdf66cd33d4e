"""The guidance view and operator interface in a real headless chromium (issue 12).

The page is Drake's Meshcat; buttons are pressed and sliders moved through
the page's DOM, the server-side state is checked, and screenshots are
checked against the voxels the activation rule says are active (projected
with the page's own camera matrices).
"""

import time

import numpy as np
import pytest

from lfdia_drake.apps.gui.headless import HeadlessPage, find_chromium
from lfdia_drake.demonstration import read_demonstration
from lfdia_drake.guidance.operator import Phase
from lfdia_drake.robot.scenario import DynamicObject, load_builtin_scenario

from .gui_fixtures import FixedSource, HandMap, fraction_with, guarded_meshcat, is_blue, is_red, is_reddish, png_to_array, project

pytestmark = pytest.mark.skipif(find_chromium() is None, reason="needs chromium (.ci/run installs it)")


#: the workpiece stays put on the bench; the test moves the device
WORKPIECE = {"workpiece": (np.array([0.0, -0.5, 0.02]), np.array([1.0, 0.0, 0.0, 0.0]))}


def blocked_below(positions, axes):
    """Red where the tool points down and x > 0.15 m (a known, visible block)."""
    return np.where((axes[:, 2] < -0.99) & (positions[:, 0] > 0.15), 1, 0)


@pytest.fixture(scope="module")
def gui(tmp_path_factory):
    """The app on guarded controls; the page opened through the GUI's front (its token URL), as `lfdia gui`."""
    from lfdia_drake.apps.gui.app import GuiApp

    scenario = load_builtin_scenario("chapter3_wall")
    hand = HandMap(scenario.task_space, blocked_below)
    source = FixedSource([-0.3, -0.55, 0.5], [0.0, 1.0, 0.0, 0.0], objects=WORKPIECE, gripper=0.0)
    with guarded_meshcat("127.0.0.31") as (_, front, controls):
        app = GuiApp(controls, scenario=scenario, hap_map=hand, source=source,
                     data_root=tmp_path_factory.mktemp("gui_data"), chunk_size=5)
        app.step()
        with HeadlessPage(front.url, width=900, height=700, timeout_s=60) as page:
            page.wait_for("typeof viewer !== 'undefined' && viewer.scene_tree.find(['guidance','voxels','near']) && "
                          "viewer.scene_tree.find(['guidance','voxels','near']).object !== undefined", timeout_s=60)
            yield app, page, source
        app.close()


def settle(app, page, n: int = 3):
    for _ in range(n):
        app.step()
    app.meshcat.Flush()  # every message is out to the page
    time.sleep(0.6)  # and rendered


def until(app, condition, timeout_s: float = 10.0):
    """Step the app until ``condition()`` holds (page events reach the server asynchronously)."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "the server did not see the page's input in time"
        app.step()
        time.sleep(0.05)


def test_red_voxels_drawn_where_the_rule_activates_them(gui):
    app, page, source = gui
    source.p, source.q = np.array([0.1, -0.55, 0.5]), np.array([0.0, 1.0, 0.0, 0.0])  # down, above all layers
    settle(app, page)
    active = app.view.last.active
    expected = app.voxels.centres[active]
    assert len(expected) == np.count_nonzero(app.voxels.centres[:, 0] > 0.15)  # every x > 0.15 voxel
    assert app.view.last.near.size and app.view.last.faded.size
    img = png_to_array(page.screenshot())
    assert fraction_with(is_red(img), project(page, app.voxels.centres[app.view.last.near])) > 0.9
    assert fraction_with(is_reddish(img), project(page, app.voxels.centres[app.view.last.faded])) > 0.8
    free = app.voxels.centres[app.voxels.centres[:, 0] < -0.15]
    assert fraction_with(is_reddish(img), project(page, free), radius=1) < 0.1
    # pointing up activates nothing: the red disappears
    source.q = np.array([1.0, 0.0, 0.0, 0.0])
    settle(app, page)
    assert app.view.last.active.size == 0
    assert fraction_with(is_reddish(png_to_array(page.screenshot())), project(page, expected), radius=1) < 0.1


def test_arrow_turns_red_near_an_active_voxel(gui):
    app, page, source = gui
    app.meshcat.SetProperty("/guidance/voxels", "visible", False)  # judge the arrow alone
    try:
        down = np.array([0.0, 1.0, 0.0, 0.0])
        for p, alert in (([-0.25, -0.55, 0.32], False), ([0.25, -0.55, 0.32], True)):
            source.p, source.q = np.array(p), down
            settle(app, page)
            assert app.view.last.alert is alert
            shaft = project(page, [np.array(p) + [0.0, 0.0, 0.06]])  # the arrow points down: shaft above the tip
            img = png_to_array(page.screenshot())
            assert fraction_with(is_red(img) if alert else is_blue(img), shaft, radius=4) == 1.0
            assert fraction_with(is_blue(img) if alert else is_red(img), shaft, radius=4) == 0.0
    finally:
        app.meshcat.SetProperty("/guidance/voxels", "visible", True)


def test_moving_a_dynamic_object_redraws_the_voxels(gui):
    app, page, source = gui
    source.p, source.q = np.array([-0.3, -0.55, 0.5]), np.array([0.0, 1.0, 0.0, 0.0])
    settle(app, page)
    before = set(app.view.last.active.tolist())
    shot_before = png_to_array(page.screenshot())
    box = DynamicObject(name="weld_box", shape="box", size=[0.1, 0.1, 0.1], position=[-0.25, -0.45, 0.2])
    changed = app.move_object(box)
    assert len(changed) > 0
    settle(app, page)
    after = set(app.view.last.active.tolist())
    new = np.array(sorted(after - before))
    assert len(new) > 0
    assert np.all(np.linalg.norm(app.voxels.centres[new] - box.position, axis=1) <= 0.5 * np.linalg.norm(box.size) + 0.05 + 1e-9)
    # judge the voxels outside the (opaque) box; those inside it are hidden by it
    outside = new[np.any(np.abs(app.voxels.centres[new] - box.position) > 0.05 + 1e-9, axis=1)]
    pixels = project(page, app.voxels.centres[outside])
    assert fraction_with(is_reddish(shot_before), pixels, radius=1) < 0.2
    # (the voxels behind the box, seen from the camera, are hidden by it: 5 or 6 of 8 show)
    assert fraction_with(is_reddish(png_to_array(page.screenshot())), pixels, radius=1) >= 0.6


def test_operator_buttons_in_the_page_drive_the_state_machine(gui):
    app, page, source = gui
    page.set_slider("Series ID", 3)
    page.set_slider("Task ID", 7)
    until(app, lambda: (app.state.series_id, app.state.task_id) == ("3", "7"))
    assert app.state.phase is Phase.UNCHECKED
    page.wait_for("Array.from(document.querySelectorAll('.dg li.function')).some(li => li.textContent.trim() === 'Check')")
    assert "Record" not in page.control_labels()
    page.click_control("Check")
    until(app, lambda: app.state.phase is Phase.READY)
    assert not app.state.has_recording
    page.wait_for("Array.from(document.querySelectorAll('.dg li.function')).some(li => li.textContent.trim() === 'Record')")
    assert "Learn" not in page.control_labels()
    page.click_control("Record")
    until(app, lambda: app.state.phase is Phase.RECORDING)
    for k in range(12):
        source.p = np.array([-0.3 + 0.01 * k, -0.55, 0.4])
        app.step()
    page.wait_for("Array.from(document.querySelectorAll('.dg li.function')).some(li => li.textContent.trim() === 'Stop')")
    assert [x for x in page.control_labels() if not x.startswith(("\u2139", "\u2026", "Why red"))] == ["Stop", "Show robot"]
    page.click_control("Stop")
    until(app, lambda: app.state.phase is Phase.READY)
    assert app.state.has_recording
    demo = read_demonstration(app.folder.demonstration)
    assert len(demo.t) >= 12 and set(demo.bodies) == {"device", "workpiece"}
    # the accuracy selector cycles through the page
    page.wait_for("Array.from(document.querySelectorAll('.dg li.function')).some(li => li.textContent.trim() === 'Accuracy: moderate')")
    page.click_control("Accuracy: moderate")
    until(app, lambda: app.state.accuracy == "high")
    # another task ID withdraws Learn until Check runs again
    page.set_slider("Task ID", 8)
    until(app, lambda: app.state.task_id == "8")
    settle(app, page, 1)
    page.wait_for("!Array.from(document.querySelectorAll('.dg li.function')).some(li => li.textContent.trim() === 'Learn')")
    assert app.state.phase is Phase.UNCHECKED


def test_reason_of_the_red_voxel_the_device_is_in_shows_in_the_panel(gui):
    app, page, source = gui
    source.p, source.q = np.array([0.25, -0.55, 0.25]), np.array([0.0, 1.0, 0.0, 0.0])
    settle(app, page)
    assert app.view.last.inside >= 0
    page.wait_for("Array.from(document.querySelectorAll('.dg li.function')).some(li => li.textContent.startsWith('Why red: out of'))")


def test_sliders_and_keyboard_move_the_device(tmp_path):
    """Teleoperation without motion capture: a slider typed in the page and a key press move the device."""
    from lfdia_drake.apps.gui.sources import SliderSource
    from lfdia_drake.guidance.poses import DOWN

    with guarded_meshcat("127.0.0.32") as (_, front, controls):
        src = SliderSource(controls, (np.array([0.1, -0.5, 0.3]), DOWN))
        np.testing.assert_allclose(src.pose(0.0)[0], [0.1, -0.5, 0.3], atol=1e-9)
        with HeadlessPage(front.url, width=640, height=480, timeout_s=60) as page:
            _teleoperate(page, src)


def _teleoperate(page, src):
    page.wait_for("Array.from(document.querySelectorAll('.dg li.has-slider .property-name'))"
                  ".some(n => n.textContent === 'device z')")
    page.set_slider("device z", 0.42)
    deadline = time.monotonic() + 10
    while abs(src.pose(0.0)[0][2] - 0.42) > 1e-9:
        assert time.monotonic() < deadline
        time.sleep(0.05)
    page.call("Input.dispatchKeyEvent", type="keyDown", code="KeyW", key="w")
    page.call("Input.dispatchKeyEvent", type="keyUp", code="KeyW", key="w")
    deadline = time.monotonic() + 10
    while abs(src.pose(0.0)[0][0] - 0.105) > 1e-9:
        assert time.monotonic() < deadline, f"x = {src.pose(0.0)[0][0]} after pressing W"
        time.sleep(0.05)


def test_learn_pressed_in_the_page_shows_the_verification_views(gui):
    """Fig. 6.4 to 6.6 appear in the page as panels once Learn has run."""
    import shutil
    from pathlib import Path

    app, page, source = gui
    demo = Path(__file__).resolve().parents[1] / "lfdia_drake" / "data" / "demonstrations" / "pick_and_place.csv"
    folder = app.data_root / "series_5" / "task_5"
    folder.mkdir(parents=True)
    shutil.copy(demo, folder / "demonstration.csv")
    page.set_slider("Series ID", 5)
    page.set_slider("Task ID", 5)
    until(app, lambda: (app.state.series_id, app.state.task_id) == ("5", "5"))
    settle(app, page, 1)
    page.click_control("Check")
    until(app, lambda: app.state.has_recording)
    settle(app, page, 1)
    page.wait_for("Array.from(document.querySelectorAll('.dg li.function')).some(li => li.textContent.trim() === 'Learn')")
    app.view.show_views([])  # no panel left from an earlier test of this module (a recording's Fig. 6.4)
    settle(app, page, 1)
    before = png_to_array(page.screenshot())
    page.click_control("Learn")
    until(app, lambda: app.state.has_task, timeout_s=60)
    settle(app, page, 2)
    assert len(app.view.panels) == 3  # recorded series with crop lines, distances, learned vs demonstrated
    # the middle of each panel's projected outline turns from the grey background to the plots' white
    regions = []
    for _, corners in app.view.panels:
        px = project(page, corners)
        (c0, r0), (c1, r1) = px.min(axis=0), px.max(axis=0)
        c0, c1, r0, r1 = (int(v) for v in (c0 + 0.3 * (c1 - c0), c1 - 0.3 * (c1 - c0), r0 + 0.3 * (r1 - r0),
                                           r1 - 0.3 * (r1 - r0)))
        assert 0 <= c0 < c1 <= before.shape[1] and 0 <= r0 < r1 <= before.shape[0], "the panel is in view"
        regions.append((r0, r1, c0, c1))

    def white(img):
        return np.array([np.mean(np.all(img[r0:r1, c0:c1] > 225, axis=-1)) for r0, r1, c0, c1 in regions])

    # the textures reach the page and are drawn asynchronously: a loaded machine may need several frames
    deadline = time.monotonic() + 20.0
    while True:
        after = png_to_array(page.screenshot())
        if np.all(white(after) > 0.5) or time.monotonic() > deadline:
            break
        settle(app, page, 1)
    # the scene behind a panel may hold some white (grid, robot links, lighting differs between renderers),
    # so the check is that the panel turns the region white, not that it was free of white before
    assert np.all(white(after) > 0.5) and np.all(white(after) - white(before) > 0.35), (white(before), white(after))
