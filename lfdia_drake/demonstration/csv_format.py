"""CSV reader and writer of demonstrations (the project's interchange format).

Layout (NOTES.md, "Demonstration file format"): a header row, then one row
per sample: ``t`` (s); per body NAME ``NAME.x NAME.y NAME.z`` (m) and
``NAME.qw NAME.qx NAME.qy NAME.qz``, optionally ``NAME.visible`` (0/1);
optionally ``gripper`` in [0, 1] (1 = closed).

The writer writes exactly that order (``device`` first, then the other
bodies in the demonstration's order, then ``gripper``). Times are written
with ``repr`` (exact round trip); poses and the gripper with 9 significant
digits, i.e. 1e-9 m resolution below 1 m and 1e-9 on quaternion components
(far below tracker noise; the rounding keeps quaternion norms within 1e-8 of
1, under the reader's ``QUAT_NORM_EXACT``). Reading a written file and writing
it again gives the same text.

The reader accepts any column order. It reports, with file, 1-based data row
(line number minus one) and column: unknown, duplicate or missing columns,
a body with only some of its columns, non-numeric or non-finite cells, rows
of the wrong length, times that do not increase strictly, gripper values
outside [0, 1], visible flags other than 0/1 and quaternions far from unit
norm (see :mod:`lfdia_drake.demonstration.container` for the thresholds; small norm
errors are normalised with a warning). Quaternion signs are made continuous.
Blank lines are skipped.
"""

from __future__ import annotations

import csv
import io
import re
import warnings
from pathlib import Path

import numpy as np

from lfdia_drake.demonstration import container as _dm
from lfdia_drake.common.errors import DemonstrationError
from lfdia_drake.common.atomic_io import atomic_write_text
from lfdia_drake.common.inputs import check_input_file
from lfdia_drake.common.values import show

#: Largest position value a demonstration file may hold (m, or mm for the plausibility check to name).
MAX_FILE_POSITION = 1.0e6

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_\-]*$")
_BODY_FIELDS = _dm.POSE_FIELDS + ("visible",)
POSE_FORMAT = "%.9g"


def _fail(message, *, path, row=None, column=None):
    raise DemonstrationError(message, path=path, row=row, column=column)


# -- header ------------------------------------------------------------------
def _parse_header(header, *, path, required_bodies):
    """Map the header to ``{"t": j, "gripper": j, "bodies": {name: {field: j}}}``."""
    names = [h.strip() for h in header]
    if len(names) == 1:
        for sep, label in ((";", "';'"), ("\t", "a tab"), ("|", "'|'"), (" ", "spaces")):
            if len(names[0].split(sep)) > 1 and names[0].split(sep)[0].strip() == "t":
                _fail(f"the header is one column separated by {label}: the separator must be ','", path=path)
    seen, unknown = {}, []
    bodies = {}
    for j, name in enumerate(names):
        if name in seen:
            _fail(f"duplicate column (also column {seen[name] + 1})", path=path, column=name)
        seen[name] = j
        if name in ("t", "gripper"):
            continue
        body, _, fld = name.rpartition(".")
        if not body or fld not in _BODY_FIELDS or not _NAME.fullmatch(body):
            unknown.append(name)
            continue
        bodies.setdefault(body, {})[fld] = j
    if unknown:
        expected = "t, gripper, NAME.x/.y/.z/.qw/.qx/.qy/.qz/.visible"
        _fail(f"unknown column(s) {', '.join(repr(u) for u in unknown)} (expected {expected})",
              path=path, column=unknown[0])
    if "t" not in seen:
        _fail("missing time column 't'", path=path, column="t")
    for body in required_bodies:
        if body not in bodies:
            cols = ", ".join(f"{body}.{f}" for f in _dm.POSE_FIELDS)
            _fail(f"missing columns of required body '{body}': {cols}", path=path, column=f"{body}.x")
    for body, fields in bodies.items():
        missing = [f"{body}.{f}" for f in _dm.POSE_FIELDS if f not in fields]
        if missing:
            _fail(f"body '{body}' has only some of its columns; missing {', '.join(missing)}",
                  path=path, column=missing[0])
    return {"t": seen["t"], "gripper": seen.get("gripper"), "bodies": bodies, "names": names}


# -- cells -----------------------------------------------------------------------
def _parse_rows(lines, names, *, path):
    """Float array (n, m) of the data rows and their 1-based row numbers."""
    values, rows = [], []
    for r, cells in enumerate(lines, start=1):
        if not cells or all(not c.strip() for c in cells):
            continue
        if len(cells) != len(names):
            _fail(f"row has {len(cells)} cells, the header has {len(names)} columns", path=path, row=r)
        try:
            values.append([float(c) for c in cells])
        except ValueError:
            for c, name in zip(cells, names):
                try:
                    float(c)
                except ValueError:
                    _fail(f"cell {c.strip()!r} is not a number", path=path, row=r, column=name)
        rows.append(r)
    return np.array(values, dtype=float).reshape(len(values), len(names)), np.array(rows, dtype=int)


def _visible(col, *, body, path, rows):
    bad = (col != 0.0) & (col != 1.0)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        _fail(f"visible flag {show(col[i])} must be 0 or 1", path=path, row=int(rows[i]), column=f"{body}.visible")
    return col == 1.0


# -- public ------------------------------------------------------------------------
def read_demonstration(path, *, min_samples: int = 2, required_bodies=(_dm.DEVICE,)):
    """Read a demonstration CSV file.

    Equal to ``read_demonstration_with_columns(path, ...)[0]`` with no extra
    columns allowed.

    Parameters
    ----------
    path : str or Path
        CSV file in the demonstration format.
    min_samples : int
        Fewest data rows accepted.
    required_bodies : sequence of str
        Bodies whose seven pose columns must be present.

    Returns
    -------
    Demonstration
        With ``source`` set to the path.

    Raises
    ------
    DemonstrationError
        On any malformed content, naming file, row and column.
    """
    return read_demonstration_with_columns(path, min_samples=min_samples, required_bodies=required_bodies)[0]


def read_demonstration_with_columns(path, *, extra_columns=(), min_samples: int = 2,
                                    required_bodies=(_dm.DEVICE,)):
    """Read a demonstration CSV that may also hold named text columns.

    ``extra_columns``: names of columns outside the format (such as the
    ``skill`` column of a reproduced task's trajectory) that are accepted
    and returned as strings. Returns ``(Demonstration, {name: (n,) str})``;
    an extra column absent from the file is absent from the dict.
    """
    path = Path(path)
    if path.is_dir():
        _fail("is a folder, not a demonstration CSV file", path=path)
    try:  # a FIFO would block the reads below, /dev/zero never end
        check_input_file(path, what="demonstration", error=DemonstrationError)
    except FileNotFoundError:
        _fail("file not found", path=path)
    header = _header_row(path)
    if header is not None and not any(c.strip() in extra_columns for c in header):
        # fast path: the numeric block parsed in C with bounded memory (long
        # recordings); any problem found on the way is re-read exactly below
        layout = _parse_header(header, path=path, required_bodies=required_bodies)
        data = _numeric_block(path, len(layout["names"]))
        if data is not None and len(data) >= min_samples:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                try:
                    demo = _build(data, np.arange(1, len(data) + 1), layout, path)
                except DemonstrationError:
                    demo = None
            if demo is not None:
                for w in caught:
                    warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
                return demo, {}
    return _read_exactly(path, extra_columns=extra_columns, min_samples=min_samples,
                         required_bodies=required_bodies)


def _header_row(path: Path):
    """The first non-blank line's cells, or None when the file cannot be read that way."""
    try:
        with open(path, encoding="utf-8-sig", newline="") as f:
            for cells in csv.reader(f):
                if any(c.strip() for c in cells):
                    return cells
                break
    except (UnicodeDecodeError, csv.Error, FileNotFoundError):
        return None
    return None


def _numeric_block(path: Path, n_columns: int):
    """The data rows as an (n, n_columns) float array, or None if any row is
    not a plain row of numbers (the exact reader then names it)."""
    try:
        with open(path, encoding="utf-8-sig") as f:
            for line in f:  # past the header
                if line.strip():
                    break
            data = np.loadtxt(f, delimiter=",", ndmin=2, dtype=float, comments=None)
    except (ValueError, UnicodeDecodeError, OSError):
        return None
    if data.size == 0 or data.shape[1] != n_columns:
        return None
    return data


def _read_exactly(path: Path, *, extra_columns, min_samples, required_bodies):
    """Row-by-row reader that locates every problem by row and column."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        _fail("file not found", path=path)
    except UnicodeDecodeError as exc:
        _fail(f"not a UTF-8 text file ({exc.reason} at byte {exc.start})", path=path)
    if not text.strip():
        _fail("file is empty (expected a header row starting with 't')", path=path)
    lines = list(csv.reader(io.StringIO(text)))
    while lines and not any(c.strip() for c in lines[0]):
        lines.pop(0)
    lines, extras = _split_columns(lines, extra_columns)
    layout = _parse_header(lines[0], path=path, required_bodies=required_bodies)
    data, rows = _parse_rows(lines[1:], layout["names"], path=path)
    if len(data) == 0:
        _fail("header only: the file has no data rows", path=path)
    if len(data) < min_samples:
        _fail(f"{len(data)} sample(s), at least {min_samples} needed", path=path)
    return _build(data, rows, layout, path), extras


def _build(data, rows, layout, path):
    """The Demonstration of parsed numeric rows (checks every value)."""
    bad = ~np.isfinite(data)
    if np.any(bad):
        i, j = (int(v) for v in np.argwhere(bad)[0])
        _fail(f"value {data[i, j]} is not finite", path=path, row=int(rows[i]), column=layout["names"][j])
    # positions beyond any unit mix-up (a workcell in mm is 1e4) would overflow the checks that follow
    pos = [j for j, name in enumerate(layout["names"]) if name.endswith((".x", ".y", ".z"))]
    huge = np.abs(data[:, pos]) > MAX_FILE_POSITION
    if np.any(huge):
        i, j = (int(v) for v in np.argwhere(huge)[0])
        _fail(f"position {data[i, pos[j]]:g} is beyond +-{MAX_FILE_POSITION:g} (MAX_FILE_POSITION)", path=path,
              row=int(rows[i]), column=layout["names"][pos[j]])
    t = data[:, layout["t"]]
    _dm.check_times(t, path=path, rows=rows)
    gripper = None
    if layout["gripper"] is not None:
        gripper = _dm.check_gripper(data[:, layout["gripper"]], len(t), path=path, rows=rows)
    bodies = {}
    for body in sorted(layout["bodies"], key=lambda b: b != _dm.DEVICE):
        cols = layout["bodies"][body]
        q = data[:, [cols[f] for f in ("qw", "qx", "qy", "qz")]]
        q = _dm.check_quaternion_norms(q, body=body, path=path, rows=rows, lenient=True)
        vis = None
        if "visible" in cols:
            vis = _visible(data[:, cols["visible"]], body=body, path=path, rows=rows)
        bodies[body] = _dm.BodyTrajectory(data[:, [cols["x"], cols["y"], cols["z"]]], q, vis, name=body)
    return _dm.Demonstration(t, bodies, gripper, str(path))


def _split_columns(lines, names):
    """Lines without the columns ``names``, and those columns' cells of the
    non-blank data rows; blank rows stay so that row numbers still count lines."""
    header = [c.strip() for c in lines[0]]
    idx = [header.index(n) for n in names if n in header]
    if not idx:
        return lines, {}
    blank = [not any(c.strip() for c in r) for r in lines]
    extras = {header[j]: np.array([r[j].strip() if j < len(r) else "" for r, b in zip(lines[1:], blank[1:])
                                   if not b]) for j in idx}
    stripped = [r if b else [c for j, c in enumerate(r) if j not in idx] for r, b in zip(lines, blank)]
    return stripped, extras


def format_demonstration(demo) -> str:
    """The CSV text of ``demo`` in the exact layout of the format."""
    if not isinstance(demo, _dm.Demonstration):
        raise DemonstrationError(f"expected a Demonstration, got {type(demo).__name__}")
    header = ["t"]
    columns = [[repr(float(v)) for v in demo.t]]
    for name in sorted(demo.bodies, key=lambda b: b != _dm.DEVICE):
        if not _NAME.fullmatch(name):
            raise DemonstrationError(f"body name {show(name)} cannot be written (letters, digits, _ and - only)")
        body = demo.bodies[name]
        header += [f"{name}.{f}" for f in _dm.POSE_FIELDS]
        pose = np.hstack([body.positions, body.quaternions])
        columns += [[POSE_FORMAT % v for v in pose[:, k]] for k in range(7)]
        if body.visible is not None:
            header.append(f"{name}.visible")
            columns.append(["1" if v else "0" for v in body.visible])
    if demo.gripper is not None:
        header.append("gripper")
        columns.append([POSE_FORMAT % v for v in demo.gripper])
    lines = [",".join(header)] + [",".join(cells) for cells in zip(*columns)]
    return "\n".join(lines) + "\n"


def write_demonstration(path, demo) -> Path:
    """Write ``demo`` as CSV to ``path`` atomically; returns the path."""
    return atomic_write_text(path, format_demonstration(demo))
