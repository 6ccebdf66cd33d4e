"""Demonstration data model and CSV format: round trips and every bad input."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from lfdia_drake.common import rotations
from lfdia_drake.demonstration import (
    BodyTrajectory,
    Demonstration,
    read_demonstration,
    write_demonstration,
)
from lfdia_drake.demonstration.csv_format import format_demonstration
from lfdia_drake.common.errors import DemonstrationError, LfdiaWarning


def _random_demo(n=40, seed=0, *, visible=False, gripper=True):
    rng = np.random.default_rng(seed)
    t = 0.25 + np.arange(n) / 100.0
    bodies = {}
    for k, name in enumerate(["device", "workpiece", "assembly_point"]):
        p = rng.uniform(-0.5, 0.5, size=(n, 3)) + 1e-6 * k
        q = rotations.normalize(rng.normal(size=(n, 4)))
        vis = rng.random(n) > 0.2 if (visible and name == "workpiece") else None
        bodies[name] = BodyTrajectory(p, q, vis, name=name)
    g = rng.uniform(0.0, 1.0, n) if gripper else None
    return Demonstration(t, bodies, g, "test")


def _write(tmp_path, text, name="d.csv"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _good_text(n=5):
    demo = _random_demo(n)
    return format_demonstration(demo)


def _replace_cell(text, row, column, value):
    lines = text.splitlines()
    header = lines[0].split(",")
    cells = lines[row].split(",")
    cells[header.index(column)] = value
    lines[row] = ",".join(cells)
    return "\n".join(lines) + "\n"


# -- round trip -----------------------------------------------------------------
def test_round_trip_within_format_precision_and_idempotent(tmp_path):
    demo = _random_demo(visible=True)
    path = write_demonstration(tmp_path / "a.csv", demo)
    back = read_demonstration(path)
    assert back.body_names == ("device", "workpiece", "assembly_point")
    np.testing.assert_array_equal(back.t, demo.t)  # times are exact
    for name in demo.body_names:
        a, b = demo.body(name), back.body(name)
        np.testing.assert_allclose(b.positions, a.positions, rtol=0, atol=1e-9)
        np.testing.assert_allclose(b.quaternions, a.quaternions, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(back.body("workpiece").visible, demo.body("workpiece").visible)
    assert back.device.visible is None
    np.testing.assert_allclose(back.gripper, demo.gripper, atol=1e-9)
    # reading and writing again reproduces the text exactly
    assert format_demonstration(back) == path.read_text()
    assert back.source == str(path)


def test_writer_layout_is_exactly_the_format():
    demo = _random_demo(3, visible=True)
    header = format_demonstration(demo).splitlines()[0].split(",")
    pose = lambda b: [f"{b}.{f}" for f in ("x", "y", "z", "qw", "qx", "qy", "qz")]  # noqa: E731
    assert header == ["t", *pose("device"), *pose("workpiece"), "workpiece.visible",
                      *pose("assembly_point"), "gripper"]


def test_reader_accepts_any_column_order(tmp_path):
    demo = _random_demo(6)
    lines = [ln.split(",") for ln in format_demonstration(demo).splitlines()]
    order = np.random.default_rng(3).permutation(len(lines[0]))
    text = "\n".join(",".join(ln[k] for k in order) for ln in lines) + "\n"
    back = read_demonstration(_write(tmp_path, text))
    assert back.body_names[0] == "device"
    np.testing.assert_allclose(back.body("assembly_point").positions,
                               demo.body("assembly_point").positions, atol=1e-9)
    np.testing.assert_array_equal(back.t, demo.t)


def test_sign_flips_are_undone_on_read(tmp_path):
    demo = _random_demo(30, gripper=False)
    q = rotations.make_continuous(demo.device.quaternions)
    flipped = q.copy()
    flipped[[3, 4, 10, 20, 21, 22]] *= -1.0
    raw = Demonstration.from_arrays(demo.t, demo.device.positions, q)
    text = format_demonstration(raw)
    lines = text.splitlines()
    head = lines[0].split(",")
    for i in range(len(q)):
        cells = lines[i + 1].split(",")
        for k, f in enumerate(("qw", "qx", "qy", "qz")):
            cells[head.index(f"device.{f}")] = "%.9g" % flipped[i, k]
        lines[i + 1] = ",".join(cells)
    back = read_demonstration(_write(tmp_path, "\n".join(lines) + "\n"))
    np.testing.assert_allclose(back.device.quaternions, q, atol=1e-8)
    dots = np.sum(back.device.quaternions[1:] * back.device.quaternions[:-1], axis=1)
    assert np.all(dots > 0.0)
    assert back.gripper is None


# -- bad files: each gives its own message with row and column ------------------------------
@pytest.mark.parametrize(
    "row, column, value, words",
    [
        (3, "t", None, ["row 3", "column 't'", "duplicates"]),
        (4, "device.y", "nan", ["row 4", "column 'device.y'", "not finite"]),
        (2, "workpiece.qz", "inf", ["row 2", "column 'workpiece.qz'", "not finite"]),
        (5, "device.x", "abc", ["row 5", "column 'device.x'", "'abc' is not a number"]),
        (2, "gripper", "1.5", ["row 2", "column 'gripper'", "outside [0, 1]"]),
        (3, "device.qw", "7", ["row 3", "column 'device.qw'", "norm"]),
    ],
)
def test_bad_cells_named_by_row_and_column(tmp_path, row, column, value, words):
    text = _good_text()
    if value is None:  # duplicate the previous time
        value = text.splitlines()[row - 1].split(",")[0]
    path = _write(tmp_path, _replace_cell(text, row, column, value))
    with pytest.raises(DemonstrationError) as info:
        read_demonstration(path)
    message = str(info.value)
    assert str(path) in message
    for w in words:
        assert w in message
    assert info.value.row == row and info.value.column == column


def test_decreasing_time(tmp_path):
    path = _write(tmp_path, _replace_cell(_good_text(), 4, "t", "0.0"))
    with pytest.raises(DemonstrationError, match=r"row 4, column 't'.*smaller than the previous"):
        read_demonstration(path)


def test_small_norm_error_is_normalised_with_warning(tmp_path):
    text = _good_text()
    head = text.splitlines()[0].split(",")
    row2 = text.splitlines()[2].split(",")
    q = np.array([float(row2[head.index(f"device.{f}")]) for f in ("qw", "qx", "qy", "qz")])
    text = _replace_cell(text, 2, "device.qw", "%.9g" % (q[0] * 1.004))
    with pytest.warns(LfdiaWarning, match="'device': 1 quaternion"):
        demo = read_demonstration(_write(tmp_path, text))
    assert np.linalg.norm(demo.device.quaternions[1]) == pytest.approx(1.0, abs=1e-12)


def test_format_rounding_does_not_warn(tmp_path):
    path = write_demonstration(tmp_path / "x.csv", _random_demo(200))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        read_demonstration(path)


@pytest.mark.parametrize(
    "mutate, words, column",
    [
        (lambda h: h.replace("device.qz", "device.qq"), ["unknown column", "'device.qq'"], "device.qq"),
        (lambda h: h + ",speed", ["unknown column", "'speed'"], "speed"),
        (lambda h: h.replace("workpiece.qz", "t"), ["duplicate column"], "t"),
    ],
)
def test_bad_header(tmp_path, mutate, words, column):
    lines = _good_text().splitlines()
    lines[0] = mutate(lines[0])
    if lines[0].endswith(",speed"):
        lines[1:] = [ln + ",1" for ln in lines[1:]]
    with pytest.raises(DemonstrationError) as info:
        read_demonstration(_write(tmp_path, "\n".join(lines) + "\n"))
    for w in words:
        assert w in str(info.value)
    assert info.value.column == column


def _drop_columns(text, predicate):
    lines = [ln.split(",") for ln in text.splitlines()]
    keep = [k for k, name in enumerate(lines[0]) if not predicate(name)]
    return "\n".join(",".join(ln[k] for k in keep) for ln in lines) + "\n"


def test_missing_device_columns(tmp_path):
    text = _drop_columns(_good_text(), lambda c: c.startswith("device."))
    with pytest.raises(DemonstrationError, match=r"column 'device.x'.*required body 'device'.*device.qz"):
        read_demonstration(_write(tmp_path, text))
    # other required bodies can be asked for
    text = _drop_columns(_good_text(), lambda c: c.startswith("workpiece."))
    with pytest.raises(DemonstrationError, match="required body 'workpiece'"):
        read_demonstration(_write(tmp_path, text), required_bodies=("device", "workpiece"))


def test_body_with_only_some_columns(tmp_path):
    text = _drop_columns(_good_text(), lambda c: c in ("workpiece.qy", "workpiece.qz"))
    with pytest.raises(DemonstrationError) as info:
        read_demonstration(_write(tmp_path, text))
    assert "body 'workpiece' has only some of its columns; missing workpiece.qy, workpiece.qz" in str(info.value)
    assert info.value.column == "workpiece.qy"


def test_missing_time_column(tmp_path):
    text = _drop_columns(_good_text(), lambda c: c == "t")
    with pytest.raises(DemonstrationError, match="missing time column 't'"):
        read_demonstration(_write(tmp_path, text))


def test_empty_header_only_too_short_ragged(tmp_path):
    with pytest.raises(DemonstrationError, match="file is empty"):
        read_demonstration(_write(tmp_path, "\n \n"))
    header = _good_text().splitlines()[0]
    with pytest.raises(DemonstrationError, match="header only"):
        read_demonstration(_write(tmp_path, header + "\n"))
    two = "\n".join(_good_text().splitlines()[:3]) + "\n"
    with pytest.raises(DemonstrationError, match="2 sample.*at least 10 needed"):
        read_demonstration(_write(tmp_path, two), min_samples=10)
    lines = _good_text().splitlines()
    lines[3] = lines[3].rsplit(",", 1)[0]
    with pytest.raises(DemonstrationError, match=r"row 3: row has 22 cells, the header has 23"):
        read_demonstration(_write(tmp_path, "\n".join(lines)))
    with pytest.raises(DemonstrationError, match="file not found"):
        read_demonstration(tmp_path / "nope.csv")


def test_bad_visible_flag(tmp_path):
    text = format_demonstration(_random_demo(5, visible=True))
    with pytest.raises(DemonstrationError, match=r"row 2, column 'workpiece.visible'.*0 or 1"):
        read_demonstration(_write(tmp_path, _replace_cell(text, 2, "workpiece.visible", "0.5")))


def test_blank_lines_skipped_and_rows_count_lines(tmp_path):
    lines = _good_text().splitlines()
    lines.insert(2, "")
    text = "\n".join(lines) + "\n\n"
    assert read_demonstration(_write(tmp_path, text)).n_samples == 5
    bad = _replace_cell(text, 4, "device.z", "x")  # line 5 of the file
    with pytest.raises(DemonstrationError, match="row 4"):
        read_demonstration(_write(tmp_path, bad))


# -- arrays ---------------------------------------------------------------------------
def test_from_arrays_validates_like_the_reader():
    n = 10
    t = np.arange(n) * 0.01
    p = np.zeros((n, 3))
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    demo = Demonstration.from_arrays(t, p, q, gripper=np.zeros(n))
    assert demo.n_samples == n and demo.sample_rate == pytest.approx(100.0)
    assert demo.duration == pytest.approx(0.09)
    t_bad = t.copy()
    t_bad[6] = t_bad[5]
    with pytest.raises(DemonstrationError, match=r"row 7, column 't'.*duplicates"):
        Demonstration.from_arrays(t_bad, p, q)
    p_bad = p.copy()
    p_bad[2, 1] = np.nan
    with pytest.raises(DemonstrationError, match=r"row 3, column 'device.y'"):
        Demonstration.from_arrays(t, p_bad, q)
    with pytest.raises(DemonstrationError, match=r"column 'gripper'.*outside"):
        Demonstration.from_arrays(t, p, q, gripper=np.full(n, 2.0))
    with pytest.raises(DemonstrationError, match=r"shape \(n, 3\)"):
        Demonstration.from_arrays(t, p[:, :2], q)
    with pytest.raises(DemonstrationError, match="has 9 samples, t has 10"):
        Demonstration.from_arrays(t, p, q, bodies={"workpiece": (p[:9], q[:9])})
    q_far = q.copy()
    q_far[4] *= 1.5
    with pytest.raises(DemonstrationError, match="row 5.*norm 1.5"):
        Demonstration.from_arrays(t, p, q_far)
    q_near = q.copy()
    q_near[4] *= 1.001
    with pytest.warns(LfdiaWarning):
        fixed = Demonstration.from_arrays(t, p, q_near)
    np.testing.assert_allclose(fixed.device.quaternions[4], [1, 0, 0, 0])
    with pytest.raises(DemonstrationError, match="norm"):  # the plain constructor is strict
        BodyTrajectory(p, q_near)


def test_constructor_restores_sign_continuity_and_freezes_arrays():
    q = rotations.from_axis_angle([0, 0, 1], np.linspace(0, 3, 20))
    q_flipped = q.copy()
    q_flipped[5:9] *= -1
    body = BodyTrajectory(np.zeros((20, 3)), q_flipped)
    np.testing.assert_allclose(body.quaternions, q)
    with pytest.raises(ValueError):
        body.positions[0, 0] = 1.0


def test_queries_slices_and_offsets():
    demo = _random_demo(40)
    assert demo.device is demo.body("device")
    with pytest.raises(DemonstrationError, match="no body 'jig'.*device, workpiece, assembly_point"):
        demo.body("jig")
    part = demo.slice_time(0.30, 0.40)
    np.testing.assert_allclose(part.t, demo.t[5:16])
    np.testing.assert_array_equal(part.body("workpiece").positions, demo.body("workpiece").positions[5:16])
    np.testing.assert_array_equal(part.gripper, demo.gripper[5:16])
    with pytest.raises(DemonstrationError, match="no samples in"):
        demo.slice_time(5.0, 6.0)
    shifted = demo.with_time_offset(-0.25)
    assert shifted.t[0] == 0.0 and shifted.duration == pytest.approx(demo.duration)
    assert demo.validate(min_samples=40) is demo
    with pytest.raises(DemonstrationError, match="at least 41 needed"):
        demo.validate(min_samples=41)
    with pytest.raises(DemonstrationError, match="missing required bodies: camera"):
        demo.validate(required_bodies=("device", "camera"))
    assert demo.issues() == []
    with pytest.raises(DemonstrationError, match="containing 'device'"):
        Demonstration(demo.t, {"workpiece": demo.body("workpiece")})


def test_issues_report_gaps_and_lost_tracking():
    demo = _random_demo(20, visible=True)
    t = demo.t.copy()
    t[10:] += 0.5
    gappy = Demonstration(t, demo.bodies, demo.gripper)
    text = " ".join(gappy.issues())
    assert "1 gap(s)" in text and "'workpiece' not visible" in text


def test_extra_text_columns_are_returned_and_rows_still_count_lines(tmp_path):
    from lfdia_drake.demonstration.csv_format import read_demonstration_with_columns

    path = tmp_path / "d.csv"
    path.write_text("t,skill,device.x,device.y,device.z,device.qw,device.qx,device.qy,device.qz\n"
                    "0,reach,0,0,0,1,0,0,0\n\n0.1,grasp,0,0,0,1,0,0,0\n0.2,grasp,0,0,x,1,0,0,0\n")
    with pytest.raises(DemonstrationError, match=r"row 4.*device.z"):
        read_demonstration_with_columns(path, extra_columns=("skill",))
    path.write_text(path.read_text().replace(",x,", ",0,"))
    demo, extras = read_demonstration_with_columns(path, extra_columns=("skill",))
    assert demo.n_samples == 3 and list(extras["skill"]) == ["reach", "grasp", "grasp"]
    with pytest.raises(DemonstrationError, match="unknown column"):
        read_demonstration(path)


def test_fast_and_exact_readers_agree_and_errors_keep_their_rows(tmp_path):
    from lfdia_drake.data import example_path
    from lfdia_drake.demonstration import csv_format as C

    path = example_path("pick_and_place.csv")
    fast, _ = C.read_demonstration_with_columns(path)
    exact, _ = C._read_exactly(path, extra_columns=(), min_samples=2, required_bodies=("device",))
    np.testing.assert_array_equal(fast.t, exact.t)
    for name in exact.bodies:
        np.testing.assert_array_equal(fast.body(name).positions, exact.body(name).positions)
        np.testing.assert_array_equal(fast.body(name).quaternions, exact.body(name).quaternions)
    lines = path.read_text().splitlines()
    cells = lines[500].split(",")
    cells[2] = "nan"
    lines[500] = ",".join(cells)
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(lines) + "\n")
    with pytest.raises(DemonstrationError, match=r"row 500, column 'device.y': value nan is not finite"):
        read_demonstration(bad)
