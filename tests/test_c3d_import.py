"""C3D import against the motion that generated the markers (issue 22): files written with ezc3d
from an analytic rigid-body motion, with lost markers, a bridged gap, a refused gap and a gripper."""

import numpy as np
import pytest

ezc3d = pytest.importorskip("ezc3d")

from lfdia_drake.cli import main  # noqa: E402
from lfdia_drake.common import rotations as rot  # noqa: E402
from lfdia_drake.common.errors import DemonstrationError  # noqa: E402
from lfdia_drake.demonstration import read_demonstration  # noqa: E402
from lfdia_drake.demonstration.c3d_import import GripperSource, read_c3d_demonstration  # noqa: E402

RATE = 100.0
# markers in the body frame B: M1 at the origin, M2 on x, M3 in the x-y plane (so B is the frame the
# importer defines), M4 off the plane
MARKERS_B = np.array([[0.0, 0.0, 0.0], [0.12, 0.0, 0.0], [0.03, 0.09, 0.0], [0.05, 0.04, 0.07]])


def motion(t):
    """X_WB(t): a circle in x-y, a bob in z, a rotation about a tilted axis by a varying angle."""
    p = np.stack([0.4 + 0.1 * np.cos(t), -0.2 + 0.1 * np.sin(t), 0.3 + 0.05 * np.sin(2 * t)], axis=1)
    axis = np.array([0.3, -0.2, 0.9]) / np.linalg.norm([0.3, -0.2, 0.9])
    q = rot.from_axis_angle(np.broadcast_to(axis, (len(t), 3)), 0.8 * np.sin(0.5 * t) + 0.2)
    return p, q


def write_c3d(path, t, *, lose=(), analog=None, events=()):
    p, q = motion(t)
    R = rot.to_rotation_matrix(q)
    P = np.einsum("nij,kj->nki", R, MARKERS_B) + p[:, None]  # (frames, 4, 3) m
    for marker, frames in lose:
        P[frames, marker] = np.nan
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [RATE]
    c["parameters"]["POINT"]["LABELS"]["value"] = ["M1", "M2", "M3", "M4"]
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    data = np.ones((4, 4, len(t)))
    data[:3] = np.transpose(P * 1000.0, (2, 1, 0))
    c["data"]["points"] = data
    if analog is not None:
        c["parameters"]["ANALOG"]["RATE"]["value"] = [10 * RATE]
        c["parameters"]["ANALOG"]["LABELS"]["value"] = ["gripper_v"]
        c["data"]["analogs"] = np.repeat(analog, 10)[None, None, :]
    for label, s in events:
        c.add_event(time=[0, s], context="General", label=label)
    c.write(str(path))
    return p, q


def test_poses_match_the_generating_motion(tmp_path):
    t = np.arange(0, 6.0, 1 / RATE)
    # M4 lost for 0.3 s (three markers remain: no gap), all but M1 lost for 0.05 s (a bridged gap)
    p, q = write_c3d(tmp_path / "a.c3d", t, lose=[(3, slice(100, 130)), (1, slice(300, 305)), (2, slice(300, 305))])
    demo = read_c3d_demonstration(tmp_path / "a.c3d", {"device": ["M1", "M2", "M3", "M4"]})
    body = demo.bodies["device"]
    np.testing.assert_allclose(demo.t, t)
    seen = body.visible
    assert (~seen).sum() == 5 and not seen[300:305].any() and seen[100:130].all()
    err_p = np.linalg.norm(body.positions - p, axis=1)
    err_deg = np.degrees(rot.angle_between(body.quaternions, q))
    assert err_p[seen].max() < 1e-4 and err_deg[seen].max() < 0.05
    # the bridged frames are interpolated: close to the smooth motion over 50 ms
    assert err_p[~seen].max() < 2e-3 and err_deg[~seen].max() < 1.0


def test_a_long_gap_is_refused_with_its_frames(tmp_path):
    t = np.arange(0, 3.0, 1 / RATE)
    write_c3d(tmp_path / "g.c3d", t, lose=[(0, slice(150, 180)), (1, slice(150, 180))])
    with pytest.raises(DemonstrationError, match=r"frames 151 to 180 \(1\.500 to 1\.790 s\)"):
        read_c3d_demonstration(tmp_path / "g.c3d", {"device": ["M1", "M2", "M3", "M4"]}, max_gap_s=0.1)


def test_gripper_from_analog_and_from_events(tmp_path):
    t = np.arange(0, 2.0, 1 / RATE)
    volts = np.where((t >= 0.5) & (t < 1.5), 5.0, 0.0)
    write_c3d(tmp_path / "a.c3d", t, analog=volts, events=[("close", 0.5), ("open", 1.5)])
    by_analog = read_c3d_demonstration(tmp_path / "a.c3d", {"device": ["M1", "M2", "M3"]},
                                       gripper=GripperSource(analog="gripper_v"))
    by_events = read_c3d_demonstration(tmp_path / "a.c3d", {"device": ["M1", "M2", "M3"]},
                                       gripper=GripperSource(close_event="close", open_event="open"))
    expected = ((t >= 0.5 - 1e-9) & (t < 1.5 - 1e-9)).astype(float)
    np.testing.assert_array_equal(by_analog.gripper, expected)
    np.testing.assert_array_equal(by_events.gripper, expected)


def test_cli_writes_a_csv_that_reads_back(tmp_path, capsys):
    t = np.arange(0, 4.0, 1 / RATE)
    p, q = write_c3d(tmp_path / "d.c3d", t, analog=np.where(t > 2, 5.0, 0.0))
    out = tmp_path / "demo.csv"
    assert main(["import-c3d", str(tmp_path / "d.c3d"), "--body", "device=M1,M2,M3,M4",
                 "--gripper-analog", "gripper_v:2.5", "--out", str(out)]) == 0
    demo = read_demonstration(out)
    np.testing.assert_allclose(demo.bodies["device"].positions, p, atol=2e-6)
    assert main(["inspect-demo", str(out)]) == 0
    capsys.readouterr()
    assert main(["import-c3d", str(tmp_path / "d.c3d"), "--body", "device=M1,M2,M9", "--out", str(out)]) == 2
    assert "no marker M9" in capsys.readouterr().err
    assert main(["import-c3d", str(tmp_path / "d.c3d"), "--body", "tool=M1,M2,M3", "--out", str(out)]) == 2
    assert "'device'" in capsys.readouterr().err


def test_a_file_that_is_not_c3d_is_refused(tmp_path):
    (tmp_path / "x.c3d").write_bytes(b"not a c3d file at all" * 10)
    with pytest.raises(DemonstrationError, match="x.c3d"):
        read_c3d_demonstration(tmp_path / "x.c3d", {"device": ["M1", "M2", "M3"]})


def test_the_output_may_not_be_the_recording(tmp_path, capsys):
    t = np.arange(0, 1.0, 1 / RATE)
    write_c3d(tmp_path / "d.c3d", t)
    before = (tmp_path / "d.c3d").read_bytes()
    assert main(["import-c3d", str(tmp_path / "d.c3d"), "--body", "device=M1,M2,M3",
                 "--out", str(tmp_path / "d.c3d")]) == 2
    assert "is the input" in capsys.readouterr().err
    assert (tmp_path / "d.c3d").read_bytes() == before
