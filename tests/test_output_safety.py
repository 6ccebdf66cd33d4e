"""Nothing the user gave is lost (issue 20, data loss): ``--out`` folders are
replaced only when lfdia wrote them, no output is an input of the same
command, stale staging of killed runs is cleaned, SIGTERM and SIGHUP are
handled like Ctrl-C.

The lfdia folders here are made by hand from the documented marker format
(docs/cli.md "Outputs"), not by the code under test.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lfdia_drake.cli import main, signals_as_interrupts
from lfdia_drake.common.errors import OutputError, Terminated
from lfdia_drake.common.outputs import check_not_input, staged_output_dir
from lfdia_drake.data import example_path
from lfdia_drake.robot.scenario import scenarios_dir

DEMO = example_path("pick_and_place.csv")
MARKER = ".lfdia-output.json"


@pytest.fixture(scope="module")
def task_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("safety") / "task.json"
    assert main(["--quiet", "learn", str(DEMO), "--out", str(path), "--accuracy", "low"]) == 0
    return path


def snapshot(folder: Path) -> dict:
    """Every file and folder below ``folder`` (hidden ones included) with its bytes."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(folder):
        rel = Path(dirpath).relative_to(folder)
        out.update({(rel / d).as_posix() + "/": None for d in dirnames})
        out.update({(rel / f).as_posix(): (Path(dirpath) / f).read_bytes() for f in filenames})
    return out


def lfdia_folder(folder: Path, files: dict) -> Path:
    """A folder as an earlier lfdia run leaves it: ``files`` and a marker listing them."""
    for name, text in files.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_bytes(text if isinstance(text, bytes) else text.encode())
    marker = {"schema": {"name": "lfdia.output", "version": 1}, "pid": 1, "complete": True,
              "files": sorted(files)}
    (folder / MARKER).write_text(json.dumps(marker))
    return folder


def leftovers(parent: Path) -> list:
    return sorted(p for p in os.listdir(parent) if ".staging-" in p or ".previous-" in p)


def err_line(capsys) -> str:
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    return lines[0]


def test_a_user_folder_is_refused_and_left_intact(tmp_path, task_file, capsys):
    """The issue's probe: the task and the user's notes in --out were deleted by a successful rollout."""
    proj = tmp_path / "proj"
    proj.mkdir()
    shutil.copy(task_file, proj / "task.json")
    (proj / "NOTES.txt").write_text("notes\n")
    before = snapshot(tmp_path)
    assert main(["rollout", str(proj / "task.json"), "--out", str(proj)]) == 2
    line = err_line(capsys)
    assert "--out" in line and "MODEL" in line and str(proj / "task.json") in line
    assert main(["rollout", str(task_file), "--out", str(proj)]) == 2
    line = err_line(capsys)
    assert str(proj) in line and "NOTES.txt" in line and "task.json" in line and "not written by lfdia" in line
    assert snapshot(tmp_path) == before
    # an lfdia folder the user added a file to is not lfdia's alone any more
    ours = lfdia_folder(tmp_path / "run", {"report.json": "{}"})
    (ours / "mine.txt").write_text("keep me")
    before = snapshot(tmp_path)
    assert main(["rollout", str(task_file), "--out", str(ours)]) == 2
    line = err_line(capsys)
    assert "mine.txt" in line and "report.json" not in line
    assert snapshot(tmp_path) == before  # nothing touched, no staging made


def test_an_earlier_lfdia_output_is_replaced(tmp_path, task_file):
    out = lfdia_folder(tmp_path / "run", {"report.json": '{"earlier": true}', "plots/old.png": "x"})
    assert main(["--quiet", "rollout", str(task_file), "--out", str(out)]) == 0
    files = {k for k, v in snapshot(out).items() if v is not None} - {MARKER}
    assert files == {"report.json", "trajectory.csv", "task_time.png"}  # the earlier run's files are gone
    marker = json.loads((out / MARKER).read_text())
    assert marker["schema"] == {"name": "lfdia.output", "version": 1} and marker["complete"] is True
    assert set(marker["files"]) == files and marker["pid"] == os.getpid()
    assert json.loads((out / "report.json").read_text())["complete"] is True
    assert main(["--quiet", "rollout", str(task_file), "--out", str(out)]) == 0  # and its own output again
    # a folder of a version before the marker: a complete report listing every file
    legacy = tmp_path / "legacy"
    legacy.mkdir()
    (legacy / "trajectory.csv").write_text("t\n0\n")
    (legacy / "report.json").write_text(json.dumps({"complete": True, "files": ["report.json", "trajectory.csv"]}))
    assert main(["--quiet", "rollout", str(task_file), "--out", str(legacy)]) == 0
    assert "earlier" not in (legacy / "report.json").read_text() and (legacy / MARKER).is_file()
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["--quiet", "rollout", str(task_file), "--out", str(empty)]) == 0
    assert (empty / "trajectory.csv").is_file()
    assert leftovers(tmp_path) == []


def _must_not_run(*args, **kwargs):
    raise AssertionError("the job started although --out was refused")


def test_the_current_folder_its_parents_and_home_are_refused_before_any_work(tmp_path, task_file, monkeypatch,
                                                                             capsys):
    import lfdia_drake.apps.example_job as example_job
    import lfdia_drake.apps.reproduce_job as reproduce_job
    import lfdia_drake.cli.experiment_commands as experiment_commands
    import lfdia_drake.mtm.reproduction as reproduction

    work = tmp_path / "work"
    (work / "sub").mkdir(parents=True)
    shutil.copy(task_file, work / "task.json")
    monkeypatch.chdir(work)
    for module, name in ((example_job, "run_example"), (reproduce_job, "run_reproduction"),
                         (experiment_commands, "run_experiment"), (reproduction, "reproduce")):
        monkeypatch.setattr(module, name, _must_not_run)
    before = snapshot(tmp_path)
    for out in (".", str(work), "..", "sub/..", str(tmp_path), "/"):
        assert main(["rollout", "task.json", "--out", out]) == 2
        assert f"--out {out}" in err_line(capsys)
    assert main(["reproduce", "task.json", "--scenario", "pick_place_example", "--out", "."]) == 2
    assert "current folder" in err_line(capsys)
    assert main(["experiment", "ch5-exp1", "--out", str(work)]) == 2
    assert "never replaced" in err_line(capsys)
    assert main(["example", "--out", "."]) == 2
    assert "never replaced" in err_line(capsys)
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.setenv("HOME", str(home))
    assert main(["rollout", "task.json", "--out", str(home)]) == 2
    assert "home folder" in err_line(capsys)
    home.rmdir()
    assert snapshot(tmp_path) == before  # no staging made, the task untouched


def test_hap_outputs_are_checked_before_the_build(tmp_path, monkeypatch, capsys):
    import lfdia_drake.hap as hap

    monkeypatch.setattr(hap, "build_hap_map", _must_not_run)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "existing").mkdir()
    scenario = tmp_path / "wall.yaml"
    shutil.copy(scenarios_dir() / "chapter3_wall.yaml", scenario)
    before = snapshot(tmp_path)
    for out in (".", "existing"):
        assert main(["hap", "--scenario", "chapter3_wall", "--out", out]) == 2
        assert f"--out {out}" in err_line(capsys)
    assert main(["hap", "--scenario", str(scenario), "--out", str(scenario)]) == 2
    assert "--scenario" in err_line(capsys)
    assert main(["hap", "--scenario", "chapter3_wall", "--out", "m.npz", "--plots", "m.npz"]) == 2
    assert "--plots" in err_line(capsys)
    assert snapshot(tmp_path) == before


def test_an_output_is_never_an_input(tmp_path, capsys):
    demo = tmp_path / "mydemo.csv"
    shutil.copy(DEMO, demo)
    original = demo.read_bytes()
    os.link(demo, tmp_path / "hardlink.csv")
    (tmp_path / "sub").mkdir()
    for out in (demo, tmp_path / "sub" / ".." / "mydemo.csv", tmp_path / "hardlink.csv"):
        for seg in ("auto", "none"):
            assert main(["learn", str(demo), "--out", str(out), "--segmentation", seg]) == 2
            line = err_line(capsys)
            assert f"--out {out}" in line and "DEMO" in line and str(demo) in line
    assert demo.read_bytes() == original
    # `sub/../mydemo.csv` lies beside sub, not in it: replacing sub loses nothing
    check_not_input({"--out": tmp_path / "sub"}, {"DEMO": tmp_path / "sub" / ".." / "mydemo.csv"},
                    replaced=("--out",))
    assert main(["generate-demo", "--out", str(tmp_path / "d.csv"), "--truth", str(tmp_path / "d.csv")]) == 2
    assert "--truth" in err_line(capsys) and not (tmp_path / "d.csv").exists()


def test_a_folder_holding_an_input_is_not_replaced(tmp_path, task_file, monkeypatch, capsys):
    import lfdia_drake.apps.reproduce_job as reproduce_job

    monkeypatch.setattr(reproduce_job, "run_reproduction", _must_not_run)
    run = lfdia_folder(tmp_path / "run", {"task.json": task_file.read_bytes(), "map.npz": b"not read",
                                          "gains.yaml": "{}\n"})
    before = snapshot(tmp_path)
    assert main(["rollout", str(run / "task.json"), "--out", str(run)]) == 2
    assert "MODEL" in err_line(capsys)
    for flag in ("--map", "--gains"):
        name = {"--map": "map.npz", "--gains": "gains.yaml"}[flag]
        assert main(["reproduce", str(task_file), "--scenario", "pick_place_example", "--out", str(run),
                     flag, str(run / name)]) == 2
        line = err_line(capsys)
        assert f"--out {run}" in line and f"{flag} {run / name}" in line
    assert snapshot(tmp_path) == before


def test_a_symbolic_link_is_not_replaced(tmp_path, task_file, capsys):
    target = lfdia_folder(tmp_path / "real", {"report.json": "{}"})
    (tmp_path / "link").symlink_to(target)
    before = snapshot(tmp_path)
    assert main(["rollout", str(task_file), "--out", str(tmp_path / "link")]) == 2
    assert "symbolic link" in err_line(capsys)
    assert snapshot(tmp_path) == before


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", ""])
    proc.wait(timeout=60)
    return proc.pid


def test_stale_staging_of_dead_runs_is_removed_and_of_live_ones_kept(tmp_path, task_file):
    dead = _dead_pid()
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    try:
        stale = lfdia_folder(tmp_path / f".run.staging-{dead}-a1b2c3", {"report.json": '{"partial": true}'})
        stale_previous = tmp_path / f".run.previous-{dead}-d4e5f6"
        stale_previous.mkdir()
        in_use = lfdia_folder(tmp_path / f".run.staging-{live.pid}-g7h8i9", {"report.json": "{}"})
        not_ours = tmp_path / f".run.staging-{dead}-j0k1l2"
        not_ours.mkdir()
        (not_ours / "data.txt").write_text("someone else's")
        other_target = lfdia_folder(tmp_path / f".other.staging-{dead}-m3n4o5", {"report.json": "{}"})
        assert main(["--quiet", "rollout", str(task_file), "--out", str(tmp_path / "run")]) == 0
        assert not stale.exists() and not stale_previous.exists()
        assert in_use.is_dir() and not_ours.is_dir() and other_target.is_dir()
        assert (not_ours / "data.txt").read_text() == "someone else's"
        assert (tmp_path / "run" / "trajectory.csv").is_file()
    finally:
        live.kill()
        live.wait(timeout=60)


def test_files_that_appear_during_the_run_stop_the_swap(tmp_path):
    out = lfdia_folder(tmp_path / "out", {"report.json": '{"earlier": true}'})
    with pytest.raises(OutputError, match="appeared during the run"):
        with staged_output_dir(out) as staging:
            (staging / "report.json").write_text("{}")
            (out / "new.txt").write_text("written while the run ran")
    assert (out / "new.txt").read_text() == "written while the run ran"
    assert (out / "report.json").read_text() == '{"earlier": true}'
    assert leftovers(tmp_path) == []


def test_sigterm_and_sighup_raise_terminated_once_in_the_main_thread():
    before = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGHUP)}
    try:
        for s in before:  # the defaults, as a terminal's shell starts a command (nohup passes SIG_IGN on)
            signal.signal(s, signal.SIG_DFL)
        for sig in (signal.SIGTERM, signal.SIGHUP):
            with pytest.raises(Terminated) as caught:
                with signals_as_interrupts():
                    try:
                        os.kill(os.getpid(), sig)
                        time.sleep(5.0)  # the handler runs at the next bytecode; this is not reached
                    except Terminated:
                        os.kill(os.getpid(), signal.SIGTERM)  # a second signal during cleanup is ignored
                        os.kill(os.getpid(), signal.SIGHUP)
                        raise
            assert caught.value.signum == sig and isinstance(caught.value, KeyboardInterrupt)
            assert all(signal.getsignal(s) == signal.SIG_DFL for s in before)  # handlers restored
        with signals_as_interrupts():  # a forked child (a HAP pool worker) dies on SIGTERM as before
            pid = os.fork()
            if pid == 0:
                os._exit(0 if signal.getsignal(signal.SIGTERM) == signal.SIG_DFL else 1)
            _, status = os.waitpid(pid, 0)
            assert os.waitstatus_to_exitcode(status) == 0
            assert signal.getsignal(signal.SIGTERM) != signal.SIG_DFL  # not in this process
        signal.signal(signal.SIGHUP, signal.SIG_IGN)  # as under nohup: stays ignored
        with signals_as_interrupts():
            os.kill(os.getpid(), signal.SIGHUP)
            assert signal.getsignal(signal.SIGHUP) == signal.SIG_IGN
    finally:
        for s, h in before.items():
            signal.signal(s, h)


def test_an_interrupt_wrapped_by_an_extension_import_is_still_an_interrupt():
    """pybind11 turns an exception raised while a module initialises into ImportError from it."""
    from lfdia_drake.cli import _exit_code, _interruption, _one_line

    try:
        try:
            raise Terminated(signal.SIGTERM)
        except Terminated as exc:
            raise ImportError("initialization failed") from exc
    except ImportError as wrapped:
        interrupt = _interruption(wrapped)
    assert isinstance(interrupt, Terminated) and _exit_code(interrupt) == 143
    assert _one_line(interrupt) == "terminated by SIGTERM"
    assert _interruption(ImportError("no module")) is None
    try:  # an error while cleaning up after Ctrl-C is not hidden behind it
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt:
            raise ZeroDivisionError
    except ZeroDivisionError as bug:
        assert _interruption(bug) is None


# lfdia with SIGHUP at its default (an ignored SIGHUP, as under nohup, would survive the exec and stay ignored)
LFDIA_SIGHUP_DEFAULT = [sys.executable, "-c", "import os, signal, sys; signal.signal(signal.SIGHUP, signal.SIG_DFL); "
                        "os.execv(sys.executable, [sys.executable, '-m', 'lfdia_drake.cli', *sys.argv[1:]])"]


@pytest.mark.parametrize("sig, code, name", [(signal.SIGTERM, 143, "SIGTERM"), (signal.SIGHUP, 129, "SIGHUP")])
def test_a_signalled_run_removes_its_staging_and_keeps_the_previous_output(tmp_path, sig, code, name):
    ex = lfdia_folder(tmp_path / "ex", {"report.json": '{"earlier": true}', "trajectory.csv": "t\n0\n"})
    before = snapshot(tmp_path)
    proc = subprocess.Popen([*LFDIA_SIGHUP_DEFAULT, "--quiet", "example", "--out", "ex", "--no-replay"],
                            cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120.0
        while not leftovers(tmp_path) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert leftovers(tmp_path), "no staging folder appeared"
        time.sleep(0.5)  # the job is under way
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=60)
    assert proc.returncode == code, err
    assert err.strip().splitlines() == [f"lfdia example: terminated by {name}"]
    assert leftovers(tmp_path) == []
    assert snapshot(tmp_path) == before and (ex / "report.json").read_text() == '{"earlier": true}'
