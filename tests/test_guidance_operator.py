"""The operator-interface state machine of thesis Section 6.2 and its Meshcat panel layout."""

import itertools

import pytest

from lfdia_drake.common.errors import GuidanceError, InputError
from lfdia_drake.guidance.operator import ACTIONS, OperatorState, Phase
from lfdia_drake.guidance.store import TaskFolder


def test_check_offers_record_for_new_ids_and_learn_for_a_recording():
    s = OperatorState().with_ids("4", "2")
    assert s.enabled() == {"check"}
    new = s.check(has_recording=False, has_task=False)
    assert new.enabled() == {"check", "record"}
    rec = s.check(has_recording=True, has_task=False)
    assert rec.enabled() == {"check", "learn"}
    learned = s.check(has_recording=True, has_task=True)
    assert learned.enabled() == {"check", "learn", "relocate", "reproduce"}


def test_full_procedure_record_learn_relocate_reproduce():
    s = OperatorState().with_ids("1", "9").check(has_recording=False, has_task=False)
    s = s.record()
    assert s.phase is Phase.RECORDING and s.enabled() == {"stop"}
    s = s.stop(samples=500)
    assert s.enabled() == {"check", "learn"}
    s = s.with_accuracy("low").learn(n_skills=6)
    assert s.accuracy == "low" and s.enabled() == {"check", "learn", "relocate", "reproduce"}
    s = s.relocate()
    assert s.enabled() == {"done"}
    with pytest.raises(GuidanceError, match="cannot change the IDs"):
        s.with_ids("2", "2")
    s = s.done().with_reproduction_mode("collaborative").reproduce(summary="ok")
    assert "collaborative" in s.message


def test_every_action_outside_enabled_is_refused():
    """For each reachable state, exactly the enabled actions go through."""
    base = OperatorState().with_ids("1", "1")
    states = [base, base.check(has_recording=False, has_task=False), base.check(has_recording=True, has_task=False),
              base.check(has_recording=True, has_task=True)]
    states += [states[1].record(), states[3].relocate()]
    calls = {"check": lambda s: s.check(has_recording=False, has_task=False), "record": OperatorState.record,
             "stop": lambda s: s.stop(samples=10), "learn": lambda s: s.learn(n_skills=1),
             "relocate": OperatorState.relocate, "done": OperatorState.done,
             "reproduce": lambda s: s.reproduce(summary="")}
    for s, action in itertools.product(states, ACTIONS):
        if action in s.enabled():
            calls[action](s)
        else:
            with pytest.raises(GuidanceError, match=f"'{action}' is not enabled"):
                calls[action](s)


def test_new_ids_withdraw_everything_but_check():
    s = OperatorState().with_ids("1", "1").check(has_recording=True, has_task=True)
    assert s.with_ids("1", "1") is s
    assert s.with_ids("1", "2").enabled() == {"check"}


def test_bad_ids_and_modes_are_named():
    with pytest.raises(InputError, match="series ID '../x'"):
        OperatorState().with_ids("../x", "1")
    with pytest.raises(InputError, match="accuracy mode 'extreme'"):
        OperatorState().with_accuracy("extreme")
    with pytest.raises(InputError, match="reproduction mode"):
        OperatorState().with_reproduction_mode("fast")
    with pytest.raises(InputError, match="backend"):
        OperatorState().with_backend("cloud")


def test_task_folder_check_finds_recordings(tmp_path):
    f = TaskFolder(tmp_path, "2", "5")
    assert f.check() == {"has_recording": False, "has_task": False}
    f.folder.mkdir(parents=True)
    f.demonstration.write_text("t\n")
    assert f.check() == {"has_recording": True, "has_task": False}
    assert f.demonstration == tmp_path / "series_2" / "task_5" / "demonstration.csv"


def test_panel_shows_exactly_the_enabled_actions_in_fig_6_1_order():
    from lfdia_drake.apps.gui.panel import WRAP, desired_controls, text_of

    s = OperatorState().with_ids("1", "1").check(has_recording=True, has_task=True)
    controls = desired_controls(s, reason="")
    buttons = [label for label, event in controls if event is not None]
    assert buttons == ["Check", "Learn", "Relocate", "Reproduce", "Accuracy: moderate", "Reproduction: testing",
                       "Run on: simulation"]
    texts = [label for label, event in controls if event is None]
    assert text_of(texts) == "\u2139 " + s.message and all(len(t) <= WRAP + 1 for t in texts) and len(texts) > 1
    rec = OperatorState().with_ids("1", "1").check(has_recording=False, has_task=False).record()
    assert [label for label, e in desired_controls(rec, reason="x") if e is not None] == ["Stop"]
    assert desired_controls(rec, reason="x")[-1] == ("Why red: x", None)
    assert desired_controls(rec, reason="x", robot_shown=False)[-2] == ("Show robot", ("toggle", "robot"))
    from lfdia_drake.apps.gui.panel import _unique

    same = _unique([("Stop", ("action", "stop")), ("Stop", None), ("Stop", None)])  # Meshcat needs distinct labels
    assert len({label for label, _ in same}) == 3 and same[0] == ("Stop", ("action", "stop"))
