"""docs/formats.md documents every field of the `cdmp-rollout-report` and of
`lfdia example`'s `example` block (issue 24)."""

from __future__ import annotations

import ast
import json
import re
from pathlib import Path

from lfdia_drake.cli import main
from lfdia_drake.data import example_path

ROOT = Path(__file__).resolve().parents[1]


def _section(start: str) -> str:
    """The formats.md text from the paragraph containing ``start`` up to the next table's end."""
    text = (ROOT / "docs" / "formats.md").read_text()
    i = text.index(start)
    table = re.search(r"\n\|.*?\n(?!\|)", text[i:], flags=re.S)
    return text[i:i + table.end()]


def _documented(section: str) -> set:
    return set(re.findall(r"`([a-z_0-9]+)`", section))


def test_every_cdmp_rollout_report_field_is_documented(tmp_path):
    model = tmp_path / "cdmp.json"
    assert main(["learn", str(example_path("pick_and_place.csv")), "--out", str(model), "--segmentation", "none",
                 "--n-basis", "20"]) == 0
    assert main(["rollout", str(model), "--out", str(tmp_path / "r")]) == 0
    report = json.loads((tmp_path / "r" / "report.json").read_text())
    assert report["schema"]["name"] == "cdmp-rollout-report"
    section = _section("schema\n`cdmp-rollout-report`")
    missing = set(report) - {"schema", "complete"} - _documented(section)  # those two: every report's
    assert not missing, f"not in docs/formats.md: {sorted(missing)}"
    assert not set(report["cdmp"]) - _documented(section)


def test_every_field_of_the_example_block_is_documented():
    """The keys `run_example` writes into report['example'] (read from its source), each in the table."""
    tree = ast.parse((ROOT / "lfdia_drake" / "apps" / "example_job.py").read_text())
    block = next(node.value for node in ast.walk(tree) if isinstance(node, ast.Assign)
                 and isinstance(node.targets[0], ast.Subscript)
                 and getattr(node.targets[0].slice, "value", None) == "example")
    keys = {k.value for k in block.keys}
    assert len(keys) >= 8
    section = _section("`lfdia example` adds an `example` block")
    missing = keys - _documented(section)
    assert not missing, f"not in docs/formats.md: {sorted(missing)}"
