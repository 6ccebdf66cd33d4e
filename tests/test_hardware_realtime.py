"""Real-time scheduling of the hardware loop's thread: applied and restored, or refused with a warning."""

import contextlib
import os
import threading

import pytest

from lfdia_drake.common.errors import InputError, LfdiaWarning
from lfdia_drake.hardware.realtime import realtime_thread

pytestmark = pytest.mark.skipif(not hasattr(os, "SCHED_FIFO"), reason="no POSIX real-time scheduling")


def _in_thread(fn):
    """Run ``fn`` in a fresh thread (the policy is per thread: the test runner's own stays untouched)."""
    out = {}

    def body():
        try:
            out["value"] = fn()
        except BaseException as exc:  # re-raised in the test
            out["error"] = exc

    t = threading.Thread(target=body)
    t.start()
    t.join(10)
    if "error" in out:
        raise out["error"]
    return out["value"]


def test_fifo_is_applied_to_the_thread_and_restored_or_refused_with_a_warning():
    def run():
        before = os.sched_getscheduler(0)
        with pytest.warns(LfdiaWarning) if not _may_use_fifo() else contextlib.nullcontext():
            with realtime_thread(10) as applied:
                inside = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
        return before, applied, inside, os.sched_getscheduler(0)

    before, applied, inside, after = _in_thread(run)
    assert after == before
    if applied:
        assert inside == (os.SCHED_FIFO, 10)
    else:
        assert inside[0] == before


def test_refusal_by_the_system_is_a_warning_and_the_body_still_runs(monkeypatch):
    def refuse(*_):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    with pytest.warns(LfdiaWarning, match="SCHED_FIFO priority 20 refused"):
        with realtime_thread(20) as applied:
            ran = True
    assert ran and applied is False


def test_none_changes_nothing_and_a_bad_priority_is_refused():
    with realtime_thread(None) as applied:
        assert applied is False
    with pytest.raises(InputError, match="realtime_priority = 500"):
        with realtime_thread(500):
            pass


def _may_use_fifo() -> bool:
    def probe():
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        except OSError:
            return False
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        return True

    return _in_thread(probe)

