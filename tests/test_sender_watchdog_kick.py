"""The sender process keeps the controller's RTDE watchdog alive from its setWatchdog to its first servoJ.

``setWatchdog`` arms the controller's watchdog at the end of the moveJ to the start; the Diagram's process then
initialises its Diagram and starts the stream. That process is ordinary (not real-time): beside CPU hogs it took
longer than the watchdog's 0.1 s (10 Hz), and the controller stopped the program before the first servoJ (three
README runs in a row, "control program stopped on the controller ... sender at t = -0.040 s"). The sender process,
the control client the watchdog watches and real-time, kicks it meanwhile. Against ``lfdia ur-sim`` with the real
ur_rtde client; judged by the stand-in's own record of its program, not by a wall clock here.
"""

from __future__ import annotations

import time

import pytest

pytest.importorskip("rtde_control")

from tests.ur_sim_fixtures import sim_state, ur_sim, wait_until  # noqa: E402


@pytest.mark.timeout(300)
def test_a_slow_control_process_between_set_watchdog_and_streaming_does_not_stop_the_program():
    from lfdia_drake.hardware.servo_process import SenderConfig, open_with_sender_process

    with ur_sim() as host:
        link = open_with_sender_process(host, config=SenderConfig())
        try:
            q = link.receive.getActualQ()
            assert link.control.moveJ(q, 0.5, 0.5)
            assert link.control.setWatchdog(10.0)  # the station's default: 0.1 s without a command stops it
            time.sleep(1.0)  # a Diagram's process ten watchdog periods slow to start its stream
            state = sim_state(host)
        finally:
            link.control.stopScript()
            link.close()  # the sender process too
        events = [text for _, text in state["events"]]
    assert state["program_running"], events
    assert any("RTDE watchdog set: 10 Hz" in e for e in events)
    assert not any("program stopped" in e for e in events), events
