"""Recording while demonstrating: chunks flushed and fsynced, a SIGKILL loses at most one chunk."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from lfdia_drake.demonstration import read_demonstration
from lfdia_drake.common.errors import DemonstrationError, InputError
from lfdia_drake.guidance.recording import DemonstrationRecorder, repair_recording


def pose_at(k: int):
    """Deterministic sample k: a helix and a turn about z."""
    a = 0.01 * k
    q = np.array([np.cos(a / 2), 0.0, 0.0, np.sin(a / 2)])
    return np.array([0.3 * np.cos(a), 0.3 * np.sin(a), 0.1 + 1e-3 * k]), q


def test_recording_reads_back_sample_for_sample(tmp_path):
    path = tmp_path / "s1" / "demonstration.csv"
    with DemonstrationRecorder(path, bodies=["workpiece", "device"], gripper=True, chunk_size=4) as rec:
        for k in range(10):
            rec.append(0.01 * k, {"device": pose_at(k), "workpiece": pose_at(2 * k)}, gripper=k / 9)
            # after each full chunk the samples are on disk
            assert rec.samples_written == 4 * ((k + 1) // 4)
    demo = read_demonstration(path)
    np.testing.assert_allclose(demo.t, 0.01 * np.arange(10))
    for k in range(10):
        p, q = pose_at(k)
        np.testing.assert_allclose(demo.bodies["device"].positions[k], p, atol=1e-9)
        np.testing.assert_allclose(demo.bodies["device"].quaternions[k], q, atol=1e-8)
        np.testing.assert_allclose(demo.bodies["workpiece"].positions[k], pose_at(2 * k)[0], atol=1e-9)
    np.testing.assert_allclose(demo.gripper, np.arange(10) / 9, atol=1e-9)


def test_recorder_refuses_bad_samples_and_existing_files(tmp_path):
    path = tmp_path / "d.csv"
    rec = DemonstrationRecorder(path)
    rec.append(0.0, {"device": pose_at(0)})
    with pytest.raises(DemonstrationError, match="does not increase"):
        rec.append(0.0, {"device": pose_at(1)})
    with pytest.raises(InputError, match="no pose for body 'device'"):
        rec.append(0.1, {})
    with pytest.raises(InputError, match="not finite"):
        rec.append(0.1, {"device": (np.array([np.nan, 0, 0]), np.array([1.0, 0, 0, 0]))})
    rec.close()
    with pytest.raises(InputError, match="already exists"):
        DemonstrationRecorder(path)
    with pytest.raises(InputError, match="must include 'device'"):
        DemonstrationRecorder(tmp_path / "e.csv", bodies=["workpiece"])


def test_repair_cuts_a_partial_last_line(tmp_path):
    path = tmp_path / "d.csv"
    with DemonstrationRecorder(path, chunk_size=1) as rec:
        for k in range(3):
            rec.append(0.1 * k, {"device": pose_at(k)})
    full = path.read_bytes()
    path.write_bytes(full + b"0.3,0.1,0.2")  # a write cut short
    with pytest.raises(DemonstrationError):
        read_demonstration(path)
    assert repair_recording(path) == len(b"0.3,0.1,0.2")
    assert path.read_bytes() == full and len(read_demonstration(path).t) == 3
    assert repair_recording(path) == 0


CHILD = textwrap.dedent("""
    import sys, time
    import numpy as np
    sys.path.insert(0, {tests!r})
    from test_guidance_recording import pose_at
    from lfdia_drake.guidance.recording import DemonstrationRecorder
    rec = DemonstrationRecorder({path!r}, chunk_size=7)
    k = 0
    while True:
        rec.append(0.005 * k, {{"device": pose_at(k)}})
        k += 1
        if k % 7 == 0:
            print(rec.samples_written, flush=True)   # the parent knows what is on disk
        time.sleep(0.002)
""")


def test_sigkill_mid_recording_keeps_every_flushed_sample(tmp_path):
    path = tmp_path / "killed.csv"
    code = CHILD.format(tests=os.path.dirname(__file__), path=str(path))
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        flushed = 0
        deadline = time.monotonic() + 60
        while flushed < 70:
            assert time.monotonic() < deadline, "the recorder did not get going"
            line = child.stdout.readline()
            assert line, "the recording process died"
            flushed = int(line)
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait(timeout=10)
    assert child.returncode == -signal.SIGKILL
    demo = read_demonstration(path)  # readable as it is: no repair needed
    n = len(demo.t)
    assert n >= flushed and n % 7 == 0  # whole chunks only, at least every one reported flushed
    np.testing.assert_allclose(demo.t, 0.005 * np.arange(n))
    for k in (0, n // 2, n - 1):
        np.testing.assert_allclose(demo.bodies["device"].positions[k], pose_at(k)[0], atol=1e-9)
