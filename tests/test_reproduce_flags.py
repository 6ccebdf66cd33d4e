"""``lfdia reproduce``'s arm and tracking flags, declared once in a table: same help, same parsing, same checks.

``data/reproduce_help_100_columns.txt`` is the help the flag-by-flag
declaration (before the table, commit cabe921) printed at 100 columns. A help
text changed on purpose is rewritten with
``COLUMNS=100 python -m lfdia_drake.cli reproduce --help > tests/data/reproduce_help_100_columns.txt``
(and the diff read).
"""

import argparse
import math
from pathlib import Path

import pytest

from lfdia_drake.cli import build_parser
from lfdia_drake.cli.reproduce_commands import ARM_AND_TRACK_OPTIONS, Bounds, check_bounds
from lfdia_drake.common.errors import InputError

HELP = Path(__file__).parent / "data" / "reproduce_help_100_columns.txt"
BASE = ["reproduce", "task.json", "--scenario", "pick_place", "--out", "out"]
#: the defaults their help texts state, by dest
DEFAULTS = {"loop_deadline_s": 0.02, "controller_watchdog_hz": 10.0, "realtime_priority": None, "loop_cpu": None,
            "stale_s": 0.05, "arm_max_tool_error_m": 0.05, "arm_max_tool_error_rad": 0.1,
            "arm_max_joint_error_rad": 0.15, "arm_max_missed_ticks": 0.02, "track": None, "lcm_url": None,
            "track_stale_s": 0.2, "track_max_speed": 1.0, "arm_tube_m": 0.02, "arm_clearance_margin_m": 0.0,
            "arm_buffer_s": 0.04, "arm_starve_s": 1.0, "no_realtime": False}


def _reproduce_parser():
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return parser, sub.choices["reproduce"]


def test_help_is_the_flag_by_flag_declarations(monkeypatch):
    monkeypatch.setenv("COLUMNS", "100")
    assert _reproduce_parser()[1].format_help() == HELP.read_text()


@pytest.mark.parametrize("argv, changed", [
    ([], {}),
    (["--arm-max-tool-error-m", "0.1", "--arm-max-tool-error-rad", "0.2", "--arm-max-joint-error-rad", "0.3",
      "--arm-max-missed-ticks", "0.5", "--arm-tube-m", "0.03", "--arm-clearance-margin-m", "0.01",
      "--arm-buffer-s", "0.1", "--arm-starve-s", "2"],
     {"arm_max_tool_error_m": 0.1, "arm_max_tool_error_rad": 0.2, "arm_max_joint_error_rad": 0.3,
      "arm_max_missed_ticks": 0.5, "arm_tube_m": 0.03, "arm_clearance_margin_m": 0.01, "arm_buffer_s": 0.1,
      "arm_starve_s": 2.0}),
    (["--track", "lcm:X", "--lcm-url", "udpm://a", "--track-stale-s", "1", "--track-max-speed", "2"],
     {"track": "lcm:X", "lcm_url": "udpm://a", "track_stale_s": 1.0, "track_max_speed": 2.0}),
    (["--loop-deadline-s", "0.03", "--controller-watchdog-hz", "20", "--realtime-priority", "50", "--loop-cpu", "1",
      "--stale-s", "0.1"],
     {"loop_deadline_s": 0.03, "controller_watchdog_hz": 20.0, "realtime_priority": 50, "loop_cpu": 1,
      "stale_s": 0.1}),
    (["--no-realtime"], {"no_realtime": True}),
    (["--arm-tube=0.05", "--arm-buf", "0.2", "--track-st", "3"],  # argparse's unique prefixes still work
     {"arm_tube_m": 0.05, "arm_buffer_s": 0.2, "track_stale_s": 3.0}),
])
def test_the_table_parses_as_the_flags_did(argv, changed):
    ns = vars(_reproduce_parser()[0].parse_args(BASE + argv))
    want = {**DEFAULTS, **changed}
    assert {k: ns[k] for k in want} == want
    assert all(type(ns[k]) is type(v) for k, v in want.items())  # ints stay ints, floats floats
    assert ns["backend"] == "sim" and ns["model"] == Path("task.json")


def test_a_typo_in_a_value_is_refused_by_argparse():
    with pytest.raises(SystemExit) as exc:
        _reproduce_parser()[0].parse_args(BASE + ["--arm-tube-m", "x"])
    assert exc.value.code == 2


def test_every_dest_is_argparses():
    dests = {a.dest for a in _reproduce_parser()[1]._actions}
    assert {o.dest for o in ARM_AND_TRACK_OPTIONS} == set(DEFAULTS) <= dests


@pytest.mark.parametrize("flag, value, message", [
    ("--controller-watchdog-hz", 0.1, "--controller-watchdog-hz 0.1 must be in [0.5, 500]"),
    ("--arm-max-tool-error-m", 2.0, "--arm-max-tool-error-m 2.0 must be in (0, 1] m"),
    ("--arm-max-tool-error-rad", 0.0, "--arm-max-tool-error-rad 0.0 must be in (0, 3.2] rad"),
    ("--arm-max-joint-error-rad", 4.0, "--arm-max-joint-error-rad 4.0 must be in (0, 3.2] rad"),
    ("--arm-tube-m", 0.0, "--arm-tube-m 0.0 must be in (0, 1] m"),
    ("--arm-clearance-margin-m", -1.0, "--arm-clearance-margin-m -1.0 must be in [0, 0.5] m"),
    ("--arm-buffer-s", 1.0, "--arm-buffer-s 1.0 must be in [0.01, 0.5] s (at least one 10 ms control period)"),
    ("--arm-max-missed-ticks", 0.0, "--arm-max-missed-ticks 0.0 must be in (0, 1]"),
    ("--arm-starve-s", 0.01, "--arm-starve-s 0.01 must be in [0.05, 10] s"),
    ("--loop-deadline-s", 0.002, "--loop-deadline-s 0.002 must be in (0.002, 5] s"),
    ("--stale-s", math.nan, "--stale-s nan must be in (0.002, 5] s"),
    ("--track-stale-s", 11.0, "--track-stale-s 11.0 must be in (0, 10] s"),
    ("--track-max-speed", 0.0, "--track-max-speed 0.0 must be in (0, 100] m/s"),
    ("--realtime-priority", 0, "--realtime-priority 0 must be in [1, 99]"),
    ("--realtime-priority", 100, "--realtime-priority 100 must be in [1, 99]"),
])
def test_out_of_range_values_are_refused_with_the_flag_and_its_interval(flag, value, message):
    args = argparse.Namespace(**DEFAULTS)
    check_bounds(args, tracking=False)
    check_bounds(args, tracking=True)  # the defaults are inside
    setattr(args, flag[2:].replace("-", "_"), value)
    with pytest.raises(InputError) as exc:
        check_bounds(args, tracking=flag.startswith("--track-"))
    assert str(exc.value) == message
    check_bounds(args, tracking=not flag.startswith("--track-"))  # the other group does not look at it


def test_interval_ends():
    half_open = Bounds(0.0, 1.0, lo_open=True)
    assert 0.0 not in half_open and 1e-12 in half_open and 1.0 in half_open and 1.0 + 1e-12 not in half_open
    closed = Bounds(0.5, 500.0)
    assert 0.5 in closed and 500.0 in closed and math.nan not in closed and math.inf not in closed
    assert str(Bounds(0.01, 0.5, hi_open=True, unit="s")) == "[0.01, 0.5) s"


@pytest.mark.parametrize("sender, diagram", [(90, 40), (41, 40), (30, 29), (2, 1), (1, None), (None, None)])
def test_the_control_diagrams_priority_stays_below_the_senders(sender, diagram):
    from lfdia_drake.cli.reproduce_commands import diagram_priority

    assert diagram_priority(sender) == diagram
    assert diagram is None or 1 <= diagram < sender
