"""Helpers for tests against ``lfdia ur-sim``: a stand-in on a random loopback address, in a subprocess.

ur_rtde hard-codes its ports (30004, 29999, 30003), so parallel stand-ins
(and test runs in other checkouts) are kept apart by address: each stand-in
gets a random 127.x.y.z. The stand-in runs in its own process because the
ur_rtde constructors hold the GIL while they wait for the controller.
"""

from __future__ import annotations

import collections
import contextlib
import json
import os
import queue
import random
import signal
import socket
import subprocess
import sys
import threading
import time

START_TIMEOUT_S = 90.0


def random_loopback() -> str:
    return f"127.{random.randint(1, 254)}.{random.randint(0, 254)}.{random.randint(1, 254)}"


@contextlib.contextmanager
def ur_sim(scenario: str = "pick_place_example", *, extra=(), cpus=None, own_session: bool = False):
    """Start ``lfdia ur-sim`` and yield its address; SIGTERM and wait at the end.

    ``cpus``: the cores the stand-in (all its threads) may run on; None: any.
    ``own_session``: in a session of its own, as from a second shell (with
    autogroup scheduling it then does not share its CPU with this session's).
    Its output is read all along (a full pipe would stop it); the start is
    bounded by :data:`START_TIMEOUT_S` even when it prints nothing.
    """
    preexec = None if cpus is None else (lambda: os.sched_setaffinity(0, cpus))
    for _ in range(5):
        host = random_loopback()
        proc = subprocess.Popen([sys.executable, "-m", "lfdia_drake.cli", "ur-sim", "--scenario", scenario,
                                 "--host", host, *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                preexec_fn=preexec, start_new_session=own_session)
        lines, errors = _drain(proc.stdout), _drain(proc.stderr)
        if _wait_for_line(lines, "listening on", START_TIMEOUT_S):
            break
        proc.kill()
        proc.wait(10)
    else:
        raise RuntimeError(f"lfdia ur-sim did not start: {''.join(errors.seen)[-2000:]}")
    try:
        yield host
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


class _Lines:
    """What a stand-in's pipe printed: the last lines, and a queue of every line for a waiter."""

    def __init__(self):
        self.seen, self.queue = collections.deque(maxlen=200), queue.Queue()


def _drain(stream) -> _Lines:
    """Read ``stream`` to its end in a daemon thread, so that the stand-in never blocks on a full pipe."""
    out = _Lines()

    def run():
        for line in stream:
            out.seen.append(line)
            out.queue.put(line)
        out.queue.put(None)

    threading.Thread(target=run, daemon=True).start()
    return out


def _wait_for_line(lines: _Lines, text: str, timeout_s: float) -> str | None:
    """The next line that contains ``text``, or None at the pipe's end or after ``timeout_s`` s."""
    deadline = time.monotonic() + timeout_s
    while (left := deadline - time.monotonic()) > 0:
        try:
            line = lines.queue.get(timeout=left)
        except queue.Empty:
            return None
        if line is None:
            return None
        if text in line:
            return line
    return None


def dashboard(host: str, line: str, *, timeout_s: float = 5.0) -> str:
    """Send one dashboard line to the stand-in and return the reply."""
    with socket.create_connection((host, 29999), timeout=timeout_s) as s:
        f = s.makefile("rb")
        f.readline()  # greeting
        s.sendall((line + "\n").encode())
        return f.readline().decode().strip()


def sim_state(host: str) -> dict:
    return json.loads(dashboard(host, "lfdia state"))


def sim_targets(host: str) -> dict:
    return json.loads(dashboard(host, "lfdia targets"))


def wait_until(predicate, timeout_s: float, interval_s: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(interval_s)
    return predicate()


#: the example scenario's block (10 x 10 x 12 cm, centre at z = 6 cm on the bench) lifted 5.5 cm and moved
#: 3.5 cm toward the jig: its top at 17.5 cm, where the verified run's carried dice passes with its bottom at
#: 15.4 cm (into the verified path; the field can lift the dice over it)
LIFTED_BLOCK = (0.47, -0.01, 0.115)
#: the stand-in's plant clearance: a sample every 50 ms of its clock, a step catching up at most 50 ms more
MAX_CLEARANCE_GAP_S = 0.1


def clearance_covered(state: dict) -> list:
    """What is wrong with the coverage of the stand-in's plant clearance (``lfdia state``), [] if nothing:
    sampled from the first servoJ to when the state was read, never more than :data:`MAX_CLEARANCE_GAP_S`
    of the stand-in's clock apart (load-independent: the count follows the run's length)."""
    c, wrong = state["clearance"], []
    if c["first_t_s"] is None or c["first_t_s"] > state["servo_t0"] + MAX_CLEARANCE_GAP_S:
        wrong.append(f"first sample at {c['first_t_s']} s, the first servoJ at {state['servo_t0']} s")
    if c["last_t_s"] is None or c["last_t_s"] < state["t"] - MAX_CLEARANCE_GAP_S:
        wrong.append(f"last sample at {c['last_t_s']} s, the state read at {state['t']} s")
    if c["max_gap_s"] > MAX_CLEARANCE_GAP_S + 1e-6:
        wrong.append(f"samples {c['max_gap_s']:.3f} s apart")
    return wrong
