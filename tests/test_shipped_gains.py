"""The shipped gains file of the example scene (issue 24): what `lfdia example` uses,
read by `--gains`, and its schema checked."""

from __future__ import annotations

from pathlib import Path

import pytest

from lfdia_drake.apps.example_job import BLOCK_GAINS, SCENARIO
from lfdia_drake.cli.reproduce_commands import load_gains
from lfdia_drake.common.errors import SchemaError
from lfdia_drake.fields.scene import build_field
from lfdia_drake.robot.scenario import load_builtin_scenario

SHIPPED = Path(__file__).resolve().parents[1] / "lfdia_drake" / "data" / "gains" / "pick_place_example.yaml"


def test_the_shipped_file_holds_the_example_gains():
    assert SCENARIO == "pick_place_example"
    assert load_gains(SHIPPED) == BLOCK_GAINS


def test_the_shipped_gains_build_the_example_scenes_field():
    """The names in the file are shapes of the example scenario (build_field refuses unknown ones)."""
    scenario = load_builtin_scenario(SCENARIO)
    ee = next(s.name for s in scenario.superquadrics if s.role == "end_effector")
    field = build_field(scenario, load_gains(SHIPPED), end_effector=ee)
    assert len(field.shapes) >= 1


def test_a_wrong_schema_is_refused_and_none_is_accepted(tmp_path):
    wrong = tmp_path / "g.yaml"
    wrong.write_text("schema: {name: cdmp, version: 1}\nblock: {iota: 1.0}\n")
    with pytest.raises(SchemaError, match="lfdia.field_gains"):
        load_gains(wrong)
    future = tmp_path / "f.yaml"
    future.write_text("schema: {name: lfdia.field_gains, version: 9}\nblock: {iota: 1.0}\n")
    with pytest.raises(SchemaError, match="version 9"):
        load_gains(future)
    plain = tmp_path / "p.yaml"
    plain.write_text("block: {iota: 2.0}\n")
    assert load_gains(plain) == {"block": {"iota": 2.0}}
