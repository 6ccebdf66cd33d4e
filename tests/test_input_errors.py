"""Bad input is refused in one line naming the file or flag, the field and the value, exit 2 (issue 20,
"Tracebacks and wrong blame"); nothing is written. Each test is a probe command of the issue."""

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from lfdia_drake.cli import main
from lfdia_drake.common.errors import InputError, SchemaError
from lfdia_drake.data import example_path

DEMO = str(example_path("pick_and_place.csv"))


@pytest.fixture(scope="module")
def task_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("input_errors") / "task.json"
    assert main(["--quiet", "learn", DEMO, "--out", str(path)]) == 0
    return path


def refused(capsys, argv, *fragments, code=2):
    """Run the CLI in-process: exit ``code``, one stderr line holding every fragment, no traceback."""
    assert main(["--quiet", *map(str, argv)]) == code
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    for f in fragments:
        assert f in lines[0], lines[0]
    return lines[0]


def edited_task(task_file, tmp_path, edit, name="edited.json", text=None):
    data = json.loads(task_file.read_text())
    edit(data)
    path = tmp_path / name
    path.write_text(text(json.dumps(data)) if text else json.dumps(data))
    return path


# -- task JSON: non-finite numbers, nesting, bounds ------------------------------------------------------------

def test_a_number_that_overflows_a_float_is_refused_at_its_path(task_file, tmp_path, capsys):
    def edit(d):
        d["skills"][0]["cdmp"]["weights"][0][0] = 12345.5

    path = edited_task(task_file, tmp_path, edit, text=lambda s: s.replace("12345.5", "1e400"))
    refused(capsys, ["rollout", path, "--out", tmp_path / "out"],
            "edited.json: skills[0].cdmp.weights[0][0] = 1e400: must be a finite number")
    assert not (tmp_path / "out").exists()


def test_a_task_nested_200000_levels_is_not_json_we_read(tmp_path, capsys):
    path = tmp_path / "deep.json"
    path.write_text("[" * 200_000 + "]" * 200_000)
    refused(capsys, ["rollout", path, "--out", tmp_path / "out"], "deep.json", "nested too deeply")


@pytest.mark.parametrize("field, value, fragment", [
    ("stiffness", 1e12, "skills[0].stiffness = 1000000000000.0"),
    ("tau_demonstration_s", 1e7, "skills[0].tau_demonstration_s = 10000000.0"),
])
def test_skill_values_beyond_their_named_limit_are_refused(task_file, tmp_path, capsys, field, value, fragment):
    def edit(d):
        s = d["skills"][0]
        s[field] = value
        s["cdmp"]["stiffness" if field == "stiffness" else "tau_s"] = [value] * 6 if field == "stiffness" else value

    path = edited_task(task_file, tmp_path, edit)
    limit = {"stiffness": "MAX_STIFFNESS", "tau_demonstration_s": "MAX_DURATION_S"}[field]
    line = refused(capsys, ["rollout", path, "--out", tmp_path / "out"], fragment, limit)
    assert "NaN" not in line


def test_huge_positions_are_refused_by_name_without_numpy_warnings(task_file, tmp_path, capsys):
    def edit(d):
        d["skills"][1]["cdmp"]["p_start_m"][0] = 1e300

    path = edited_task(task_file, tmp_path, edit)
    refused(capsys, ["rollout", path, "--out", tmp_path / "out"], "skills[1].cdmp.p_start_m[0] = 1e+300",
            "MAX_POSITION_M")  # refused() also asserts no RuntimeWarning line


def test_taus_beyond_the_duration_limit(task_file, tmp_path, capsys):
    refused(capsys, ["rollout", task_file, "--taus", "1e7,1,1,1,1,1", "--out", tmp_path / "out"],
            "taus", "MAX_DURATION_S", "10000000.0")


# -- flags -------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("value, fragment", [
    ("0.55,-0.2,0.04,1e308", "--workpiece yaw"),  # was a 'math domain error' traceback
    ("1e308,-0.2,0.04,0", "--workpiece x,y,z"),  # was blamed on p_start
])
def test_workpiece_values_are_checked_with_a_bound_naming_the_flag(task_file, tmp_path, capsys, value, fragment):
    line = refused(capsys, ["rollout", task_file, "--workpiece", value, "--out", tmp_path / "out"], fragment)
    assert "p_start" not in line and "1e+308" in line


@pytest.mark.parametrize("value, fragment", [("1e308,0,0.04,0", "--workpiece x,y,z"),
                                             ("0.5,0,0.04,1e308", "--workpiece yaw")])
def test_generate_demo_workpiece_is_bounded_by_the_flag(tmp_path, capsys, value, fragment):
    refused(capsys, ["generate-demo", "--workpiece", value, "--out", tmp_path / "d.csv"], fragment, "1e+308")


def test_generate_demo_rate_and_speed_have_named_limits(tmp_path, capsys):
    refused(capsys, ["generate-demo", "--rate", "1e7", "--out", tmp_path / "d.csv"], "rate", "MAX_RATE_HZ")
    refused(capsys, ["generate-demo", "--speed", "1e-9", "--out", tmp_path / "d.csv"], "speed", "MAX_SPEED_FACTOR")
    assert not list(tmp_path.iterdir())


def test_hap_workers_below_one_are_refused(tmp_path, capsys):
    refused(capsys, ["hap", "--scenario", "chapter3_wall", "--workers", "0", "--out", tmp_path / "m.npz"],
            "--workers 0", ">= 1")
    assert not list(tmp_path.iterdir())


# -- files that are not regular files -------------------------------------------------------------------------

@pytest.fixture
def fifo(tmp_path):
    path = tmp_path / "fifo.csv"
    os.mkfifo(path)
    return path


@pytest.mark.timeout(60)
def test_a_fifo_or_a_device_is_refused_without_reading(fifo, tmp_path, capsys):
    # would block forever (no writer) or read without end; every file input goes through common/inputs.py
    refused(capsys, ["learn", fifo, "--out", tmp_path / "t.json"], "fifo.csv", "FIFO", "not a regular file")
    refused(capsys, ["inspect-demo", "/dev/zero"], "/dev/zero", "character device")
    refused(capsys, ["rollout", fifo, "--out", tmp_path / "o"], "fifo.csv", "FIFO")
    refused(capsys, ["hap-report", fifo], "fifo.csv", "FIFO")
    refused(capsys, ["hap", "--scenario", fifo, "--out", tmp_path / "m.npz"], "fifo.csv", "FIFO")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fifo.csv"]


def test_read_input_bytes_bounds_the_size(tmp_path):
    from lfdia_drake.common.inputs import check_input_file, read_input_bytes

    path = tmp_path / "big.json"
    path.write_bytes(b"x" * 101)
    with pytest.raises(InputError, match=r"big\.json: is 101 bytes, more than the 100 byte limit"):
        read_input_bytes(path, what="JSON file", limit=100)
    assert read_input_bytes(path, limit=101) == b"x" * 101
    with pytest.raises(InputError, match="a folder"):
        check_input_file(tmp_path)
    with pytest.raises(FileNotFoundError):
        check_input_file(tmp_path / "missing")


def test_json_nan_literals_are_left_to_the_schema_and_overflow_is_refused(tmp_path):
    from lfdia_drake.common.json_schema import load_json_text

    path = tmp_path / "x.json"
    path.write_text('{"a": [1, {"t_s": NaN}]}')
    assert load_json_text(path)["a"][1]["t_s"] == "NaN"  # the task schema accepts NaN there
    with pytest.raises(SchemaError, match=r"a\[1\]\.t_s = NaN: must be a finite number"):
        load_json_text(path, allow_non_finite=False)
    path.write_text('{"a": {"b": [0.5, -2e999]}}')
    with pytest.raises(SchemaError, match=r"x\.json: a\.b\[1\] = -2e999: must be a finite number"):
        load_json_text(path)
    assert math.isinf(float("-2e999"))  # what json.loads would have let through


# -- hap workers die with the caller -----------------------------------------------------------------------

def _children(pid):
    kids = []
    for t in os.listdir(f"/proc/{pid}/task"):
        try:
            kids += Path(f"/proc/{pid}/task/{t}/children").read_text().split()
        except OSError:
            pass
    return [int(k) for k in kids]


def _alive(pid):
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_hap_workers_die_with_a_killed_parent(tmp_path, sig):
    proc = subprocess.Popen([sys.executable, "-m", "lfdia_drake.cli", "--quiet", "hap", "--scenario",
                             "chapter3_wall", "--workers", "2", "--out", str(tmp_path / "m.npz")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and len(_children(proc.pid)) < 2 and proc.poll() is None:
            time.sleep(0.1)
        workers = _children(proc.pid)
        assert len(workers) == 2, "the pool did not start"
        proc.send_signal(sig)
        proc.wait(timeout=30)
        # the workers held the caller's pipes: communicate returns once they are closed
        proc.communicate(timeout=30)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.1)
        assert not any(_alive(w) for w in workers)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not (tmp_path / "m.npz").exists()


# -- HAP maps: damaged, edited or inconsistent files ------------------------------------------------------------

@pytest.fixture(scope="module")
def map_file(tmp_path_factory):
    from lfdia_drake.hap import build_hap_map
    from tests.hap_fixtures import small_wall_scenario

    path = tmp_path_factory.mktemp("maps") / "small.npz"
    build_hap_map(small_wall_scenario()).save(path)
    return path


def test_a_truncated_map_is_not_a_hap_map_npz(map_file, task_file, tmp_path, capsys):
    cut = tmp_path / "cut.npz"
    cut.write_bytes(map_file.read_bytes()[:5000])  # was a BadZipFile traceback
    refused(capsys, ["hap-report", cut], "cut.npz", "not a HAP map NPZ")
    refused(capsys, ["reproduce", task_file, "--scenario", "pick_place_example", "--map", cut,
                     "--out", tmp_path / "out"], "cut.npz", "not a HAP map NPZ")
    assert not (tmp_path / "out").exists()


def test_a_task_json_given_as_a_map_gets_no_pickle_advice(task_file, capsys):
    line = refused(capsys, ["hap-report", task_file], "task.json", "not a HAP map NPZ")
    assert "pickle" not in line


def test_an_edited_array_is_named_by_its_digest(map_file, tmp_path, capsys):
    from tests.hap_fixtures import npz_arrays, write_edited_map

    a = npz_arrays(map_file)
    assert (a["status"] != 0).any()  # the probe: every pose made 'reproducible', R* 100 %
    a["status"][:] = 0
    path = write_edited_map(tmp_path / "status.npz", a)
    line = refused(capsys, ["hap-report", path], "status.npz", "array 'status'", "sha256")
    assert "100.0 %" not in line


@pytest.mark.parametrize("edit, fragment", [
    # status set to 'reproducible' everywhere, digests recomputed: the status follows from the other arrays
    (lambda a, m: a["status"].__setitem__(slice(None), 0),
     "array 'status' disagrees with n_ik, free and the subspaces"),
    (lambda a, m: a.__setitem__("status", a["status"][:1]), "array 'status' has shape (1,)"),  # was '8190.0 %'
    (lambda a, m: a.__setitem__("branches", np.zeros((20000, 8, 6))), "array 'branches' has shape (20000, 8, 6)"),
    (lambda a, m: m.__setitem__("roots", m["roots"] + [5, 6]), "meta.roots has 3 entries for 1 subspace(s)"),
    (lambda a, m: m.__setitem__("roots", [10**6]), "meta.roots = [1000000] names poses beyond the 210"),
    (lambda a, m: m.__setitem__("dynamic_objects", [{"name": "b", "colour": "red"}]),
     "meta.dynamic_objects[0] has unknown field 'colour'"),
    (lambda a, m: m.__setitem__("subspace_sizes", [210]), "meta.subspace_sizes = [210] disagrees"),
    (lambda a, m: a["subspace_parent"].__setitem__((0, 0), 500), "array 'subspace_parent' holds"),
])
def test_map_arrays_are_checked_against_each_other(map_file, tmp_path, capsys, edit, fragment):
    from tests.hap_fixtures import npz_arrays, write_edited_map

    a = npz_arrays(map_file)
    meta = json.loads(str(a["meta"]))
    edit(a, meta)
    path = write_edited_map(tmp_path / "edited.npz", a, meta=meta, rehash=True)
    refused(capsys, ["hap-report", path], "edited.npz", fragment)


def test_a_map_with_an_unknown_dynamic_object_field_is_refused_on_load(map_file, tmp_path):
    from lfdia_drake.hap import HapMap
    from tests.hap_fixtures import npz_arrays, small_wall_scenario, write_edited_map

    a = npz_arrays(map_file)
    meta = json.loads(str(a["meta"]))
    meta["dynamic_objects"] = [{"name": "b", "colour": "red"}]  # was a TypeError in DynamicObject(**d)
    path = write_edited_map(tmp_path / "dyn.npz", a, meta=meta, rehash=True)
    with pytest.raises(SchemaError, match=r"dyn\.npz: meta\.dynamic_objects\[0\] has unknown field 'colour'"):
        HapMap.load(path, scenario=small_wall_scenario())
    meta["dynamic_objects"] = [{"name": "b", "shape": "box", "size": [-1.0, 0.1, 0.1]}]
    path = write_edited_map(tmp_path / "dyn.npz", a, meta=meta, rehash=True)
    with pytest.raises(SchemaError, match=r"dyn\.npz: meta\.dynamic_objects\[0\]: "):
        HapMap.load(path, scenario=small_wall_scenario())


def test_a_saved_map_loads_and_reports_what_its_arrays_say(map_file, capsys):
    from lfdia_drake.hap import HapMap
    from lfdia_drake.hap.storage import static_status
    from tests.hap_fixtures import npz_arrays, small_wall_scenario

    loaded = HapMap.load(map_file, scenario=small_wall_scenario())
    assert main(["hap-report", str(map_file), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["r_star_size"] == loaded.r_star_size == int((static_status(npz_arrays(map_file)) == 0).sum())


# -- --gains, goals, demonstrations ----------------------------------------------------------------------------

def test_a_gains_key_that_is_not_a_field_is_named(task_file, tmp_path, capsys):
    gains = tmp_path / "gains.yaml"
    gains.write_text("block:\n  lambda: [1, 1, 1, 0, 0, 0]\n")  # lam: (was a TypeError traceback)
    refused(capsys, ["reproduce", task_file, "--scenario", "pick_place_example", "--gains", gains,
                     "--out", tmp_path / "out"], "--gains", "gains.yaml", "'block'", "unknown field 'lambda'",
            "lam")
    gains.write_text("block: 3\n")
    refused(capsys, ["reproduce", task_file, "--scenario", "pick_place_example", "--gains", gains,
                     "--out", tmp_path / "out"], "--gains", "'block'", "expected a mapping")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("skill, key, fragment", [
    (-1, "X_FGoal", "skills[5] ('reach').X_WGoal"),  # the final, world-frame skill: X_FGoal was ignored
    (1, "X_WGoal", "skills[1] ('grasp').X_WGoal"),  # a workpiece-frame skill: X_WGoal was ignored
])
def test_a_goal_edited_in_one_frame_only_is_refused(task_file, tmp_path, capsys, skill, key, fragment):
    def edit(d):
        d["skills"][skill][key]["p_m"][2] += 0.05

    path = edited_task(task_file, tmp_path, edit)
    refused(capsys, ["rollout", path, "--out", tmp_path / "out"], "edited.json", fragment, "disagrees",
            "by 50 mm", "edit both or neither")


def _demo_rows():
    import csv

    return list(csv.reader(open(DEMO)))


def _write_rows(path, rows):
    import csv

    with open(path, "w", newline="") as f:
        csv.writer(f).writerows(rows)
    return path


def test_a_ten_second_tracking_gap_is_refused_unless_allowed(tmp_path, capsys):
    rows = _demo_rows()
    head, body = rows[0], rows[1:]
    body = [[f"{float(r[0]) + 10.0:.6f}" if float(r[0]) > 12.0 else r[0], *r[1:]] for r in body]
    demo = _write_rows(tmp_path / "gap.csv", [head, *body])
    refused(capsys, ["learn", demo, "--out", tmp_path / "t.json"], "gap.csv", "no sample for 10 s after t = 12",
            "MAX_TRACKING_GAP_S", "--allow-implausible")
    assert not (tmp_path / "t.json").exists()
    assert main(["--quiet", "learn", str(demo), "--out", str(tmp_path / "t.json"), "--allow-implausible"]) == 0
    assert "no sample for 10 s" in capsys.readouterr().out  # printed as a warning when allowed


def test_huge_demonstration_positions_are_refused_before_any_arithmetic(tmp_path, capsys, recwarn):
    rows = _demo_rows()
    head = rows[0]
    j = head.index("device.x")
    body = [[*r[:j], "1e308" if i % 2 else "-1e308", *r[j + 1:]] for i, r in enumerate(rows[1:])]
    demo = _write_rows(tmp_path / "huge.csv", [head, *body])
    refused(capsys, ["learn", demo, "--out", tmp_path / "t.json"], "huge.csv", "row 1", "'device.x'",
            "-1e+308", "MAX_FILE_POSITION")
    refused(capsys, ["inspect-demo", demo], "huge.csv", "MAX_FILE_POSITION")
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]


def test_rollout_start_and_goal_are_bounded(task_file, tmp_path, capsys):
    refused(capsys, ["rollout", task_file, "--start", "1e300,0,0", "--out", tmp_path / "o"], "--start",
            "MAX_POSITION_M")
    refused(capsys, ["rollout", task_file, "--goal", "0,1e300,0", "--out", tmp_path / "o"], "--goal",
            "MAX_POSITION_M")


@pytest.mark.parametrize("value", ["1\n", "a\n", "ok\nsecond line"])
def test_check_id_refuses_a_trailing_newline(value):
    from lfdia_drake.guidance.operator import check_id

    with pytest.raises(InputError, match="series ID"):
        check_id("series", value)
    assert check_id("series", value.split("\n")[0]) == value.split("\n")[0]


# -- the stand-in ----------------------------------------------------------------------------------------------

def _dashboard(admin):
    """serve_dashboard on one end of a socket pair (no port); the test talks on the other."""
    import socket
    import threading
    import types

    from lfdia_drake.apps.ur_sim_servers import serve_dashboard

    sim = types.SimpleNamespace(lock=threading.Lock(), controller=None, dashboard=None, admin=admin)
    ours, theirs = socket.socketpair()
    ours.settimeout(20)
    thread = threading.Thread(target=serve_dashboard, args=(sim, theirs), daemon=True)
    thread.start()
    reader = ours.makefile("rb")
    reader.readline()  # the welcome line
    return ours, reader, thread


def test_a_bad_stall_gets_an_error_line_and_the_connection_stays():
    import threading
    import types

    from lfdia_drake.apps.ur_sim import UrSim

    fake = types.SimpleNamespace(lock=threading.Lock(), controller=None, stall_until=0.0)
    sock, reader, thread = _dashboard(lambda cmd: UrSim.admin(fake, cmd))
    try:
        for command in (b"lfdia stall abc", b"lfdia stall -1", b"lfdia stall nan", b"lfdia unplug"):
            sock.sendall(command + b"\n")
            line = reader.readline().decode()
            assert line.startswith("error: lfdia ") and "needs seconds" in line, line
        sock.sendall(b"lfdia stall 0.5\n")
        assert reader.readline().decode().strip() == "stalling 0.5 s"  # the connection thread survived
        assert fake.stall_until > 0
    finally:
        reader.close()
        sock.close()
    thread.join(10)
    assert not thread.is_alive()


def test_an_over_long_dashboard_line_closes_the_connection():
    from lfdia_drake.apps.ur_sim_servers import MAX_DASHBOARD_LINE

    sock, reader, thread = _dashboard(lambda cmd: "ok")
    try:
        sock.sendall(b"x" * (MAX_DASHBOARD_LINE + 1))  # no newline: never a complete line
        line = reader.readline().decode()
        assert "longer than" in line and "MAX_DASHBOARD_LINE" in line
        assert reader.readline() == b""  # closed by the stand-in
    finally:
        reader.close()
        sock.close()
    thread.join(10)
    assert not thread.is_alive()


def test_a_workpiece_inside_the_block_is_refused(task_file, tmp_path, capsys):
    # pick_place_example's block: a 10 x 10 x 12 cm box centred at (0.50, -0.045, 0.06)
    for argv in (["reproduce", task_file, "--scenario", "pick_place_example", "--out", tmp_path / "out"],
                 ["ur-sim", "--scenario", "pick_place_example", "--task", task_file, "--host", "127.0.0.93"]):
        refused(capsys, [*argv, "--workpiece", "0.5,-0.045,0.04,0"], "--workpiece", "penetrate 'block'",
                "pick_place_example")
    assert not (tmp_path / "out").exists()


def test_the_workpiece_check_separates_along_the_objects_axes():
    from lfdia_drake.diagrams.station import DICE_EDGE_M, check_workpiece_clear
    from lfdia_drake.robot.scenario import DynamicObject, Scenario

    s = Scenario(name="s", dynamic_objects=[DynamicObject(name="b", size=[0.1, 0.1, 0.1])])
    up = np.array([1.0, 0.0, 0.0, 0.0])
    touching = 0.05 + DICE_EDGE_M / 2  # faces in contact: not penetration
    check_workpiece_clear((np.array([touching, 0.0, 0.0]), up), s)
    with pytest.raises(InputError, match="by 10 mm"):
        check_workpiece_clear((np.array([touching - 0.01, 0.0, 0.0]), up), s)
    # turned 45 deg about z the dice reaches DICE_EDGE_M / sqrt(2) along x: now it penetrates
    turned = np.array([np.cos(np.pi / 8), 0.0, 0.0, np.sin(np.pi / 8)])
    with pytest.raises(InputError, match="penetrate 'b'"):
        check_workpiece_clear((np.array([touching + 0.01, 0.0, 0.0]), turned), s)


def test_rollout_steps_and_fit_stiffness_have_named_limits(task_file, tmp_path, capsys):
    refused(capsys, ["rollout", task_file, "--dt", "1e-9", "--out", tmp_path / "o"], "dt = 1e-09",
            "MAX_ROLLOUT_STEPS")  # was an allocation of 1.6 GiB per array
    refused(capsys, ["learn", DEMO, "--segmentation", "none", "--stiffness", "1e12", "--out", tmp_path / "c.json"],
            "stiffness", "MAX_STIFFNESS", "1000000000000.0")
    assert not list(tmp_path.iterdir())
