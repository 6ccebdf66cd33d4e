"""Well-formed but unusable demonstrations are named for what is wrong with them."""

import csv
import subprocess
import sys

import numpy as np
import pytest

from lfdia_drake.data import example_path
from lfdia_drake.demonstration import read_demonstration
from lfdia_drake.demonstration.plausibility import check_plausibility

DEMO = example_path("pick_and_place.csv")


def _rewrite(tmp_path, name, transform, rows=None):
    src = list(csv.reader(open(DEMO)))
    header, data = src[0], src[1:] if rows is None else src[1:rows + 1]
    pos = [j for j, c in enumerate(header) if c.endswith((".x", ".y", ".z"))]
    path = tmp_path / name
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for r in data:
            w.writerow(transform(r, pos))
    return path


def _mm(r, pos):
    return [repr(float(v) * 1000) if j in pos else v for j, v in enumerate(r)]


def _ms(r, pos):
    return [repr(float(v) * 1000) if j == 0 else v for j, v in enumerate(r)]


def _still(r, pos, first=[]):
    first = first or first.extend(r) or first
    return [r[0]] + first[1:]


def test_the_shipped_demonstration_is_plausible():
    assert check_plausibility(read_demonstration(DEMO)) == []


@pytest.mark.parametrize("name, transform, rows, check, cause", [
    ("mm.csv", _mm, None, "extent", "positions look like millimetres"),
    ("ms.csv", _ms, None, "rate", "times look like milliseconds"),
    ("still.csv", _still, 300, "motion", "no motion to learn"),
    ("three.csv", lambda r, pos: r, 3, "samples", "only 3 samples"),
])
def test_implausible_files_warn_in_inspect_and_are_refused_by_learn(tmp_path, name, transform, rows, check, cause):
    path = _rewrite(tmp_path, name, transform, rows)
    found = check_plausibility(read_demonstration(path))
    assert check in [c.check for c in found] and any(cause in c.message for c in found)
    lfdia = [sys.executable, "-m", "lfdia_drake.cli"]
    inspect = subprocess.run([*lfdia, "inspect-demo", str(path)], capture_output=True, text=True, timeout=60)
    assert inspect.returncode == 0 and cause in inspect.stdout and "issues:   none" not in inspect.stdout
    out = tmp_path / "t.json"
    learn = subprocess.run([*lfdia, "learn", str(path), "--out", str(out), "--segmentation", "none"],
                           capture_output=True, text=True, timeout=60)
    assert learn.returncode == 2 and not out.exists()
    assert "--allow-implausible" in learn.stderr or "at least" in learn.stderr


def test_learn_goes_on_when_allowed(tmp_path):
    path = _rewrite(tmp_path, "mm.csv", _mm)
    out = tmp_path / "t.json"
    res = subprocess.run([sys.executable, "-m", "lfdia_drake.cli", "learn", str(path), "--out", str(out),
                          "--segmentation", "none", "--allow-implausible"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0 and out.exists() and "millimetres" in res.stdout


def test_a_semicolon_file_is_told_its_separator(tmp_path):
    from lfdia_drake.common.errors import DemonstrationError

    rows = list(csv.reader(open(DEMO)))[:20]
    path = tmp_path / "semi.csv"
    path.write_text("\n".join(";".join(r) for r in rows) + "\n")
    with pytest.raises(DemonstrationError, match="separated by ';': the separator must be ','"):
        read_demonstration(path)


def test_messages_show_plain_numbers(tmp_path):
    res = subprocess.run([sys.executable, "-m", "lfdia_drake.cli", "rollout", str(tmp_path / "none.json"),
                          "--out", str(tmp_path / "o")], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "np.float64" not in res.stderr
    code = ("import numpy as np; from lfdia_drake.cli import _plain_numbers; _plain_numbers(); "
            "print(f'{np.float64(4.0)!r}')")
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout.strip() == "4.0"
