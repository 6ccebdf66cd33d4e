"""Connecting to a UR controller with ur_rtde, with timeouts that the library itself lacks.

``ur_rtde``'s constructors block while holding Python's GIL: a peer that
accepts TCP but never answers RTDE would hang the whole program (no other
Python thread, no signal handler runs). So before constructing anything we
speak the handshakes ourselves with socket timeouts -- RTDE protocol and
controller version (30004), the dashboard greeting and version (29999), a
TCP connect to the script port (30003) -- and only a controller that
answered all of them is handed to ur_rtde. As a last resort against a peer
that dies between probe and constructor, :func:`faulthandler.dump_traceback_later`
ends the process with a traceback instead of hanging forever.
"""

from __future__ import annotations

import faulthandler
import socket
import struct
import sys
from contextlib import contextmanager
from dataclasses import dataclass

from lfdia_drake.common.errors import HardwareError
from lfdia_drake.hardware.rtde_wire import PROTOCOL_VERSION, Message, MessageReader, pack_message, recv_message

RTDE_PORT, DASHBOARD_PORT, SCRIPT_PORT = 30004, 29999, 30003


def _connect(host: str, port: int, timeout_s: float, what: str) -> socket.socket:
    try:
        return socket.create_connection((host, port), timeout=timeout_s)
    except socket.timeout as exc:
        raise HardwareError(f"{what} at {host}:{port}: connect timed out after {timeout_s:g} s") from exc
    except OSError as exc:
        raise HardwareError(f"{what} at {host}:{port}: cannot connect ({exc.strerror or exc})") from exc


def probe_rtde(host: str, *, timeout_s: float = 2.0) -> tuple:
    """RTDE handshake with timeouts; returns the controller version (major, minor, bugfix, build)."""
    with _connect(host, RTDE_PORT, timeout_s, "RTDE") as s:
        reader = MessageReader()
        s.sendall(pack_message(Message.REQUEST_PROTOCOL_VERSION, struct.pack(">H", PROTOCOL_VERSION)))
        kind, payload = recv_message(s, reader, what=f"the RTDE protocol request to {host}")
        if kind != Message.REQUEST_PROTOCOL_VERSION or not payload or not payload[0]:
            raise HardwareError(f"RTDE at {host}: protocol version {PROTOCOL_VERSION} refused (reply type {kind})")
        s.sendall(pack_message(Message.GET_URCONTROL_VERSION))
        kind, payload = recv_message(s, reader, what=f"the controller version request to {host}")
        if kind != Message.GET_URCONTROL_VERSION or len(payload) < 16:
            raise HardwareError(f"RTDE at {host}: malformed controller version reply (type {kind})")
        return struct.unpack(">IIII", payload[:16])


def probe_dashboard(host: str, *, timeout_s: float = 2.0) -> str:
    """Dashboard greeting and ``PolyscopeVersion`` with timeouts; returns the version line."""
    with _connect(host, DASHBOARD_PORT, timeout_s, "dashboard server") as s:
        f = s.makefile("rb")
        try:
            greeting = f.readline().decode(errors="replace").strip()
            s.sendall(b"PolyscopeVersion\n")
            version = f.readline().decode(errors="replace").strip()
        except socket.timeout as exc:
            raise HardwareError(f"dashboard server at {host}: no answer within {timeout_s:g} s") from exc
        if not greeting or not version:
            raise HardwareError(f"dashboard server at {host}: closed the connection during the greeting")
        return version


def dashboard_lines(host: str, lines, *, timeout_s: float = 2.0) -> list:
    """Send each of ``lines`` to the dashboard server (29999) on one connection; returns the replies."""
    with _connect(host, DASHBOARD_PORT, timeout_s, "dashboard server") as s:
        f = s.makefile("rb")
        replies = []
        try:
            f.readline()  # greeting
            for line in lines:
                s.sendall(line.encode() + b"\n")
                replies.append(f.readline().decode(errors="replace").strip())
        except socket.timeout as exc:
            raise HardwareError(f"dashboard server at {host}: no answer within {timeout_s:g} s") from exc
        if any(not r for r in replies):
            raise HardwareError(f"dashboard server at {host}: closed the connection")
        return replies


#: the stand-in's PolyscopeVersion reply ends with this (``lfdia ur-sim``; no UR controller says it)
STAND_IN_MARK = "(lfdia ur-sim)"


def probe_arm(host: str, *, timeout_s: float = 2.0) -> dict:
    """Is the arm ready to be driven? Checked before any long work, with socket timeouts only.

    The controller must answer on every port ur_rtde uses
    (:func:`probe_controller`) and, on PolyScope 5 (the dashboard server),
    be powered with its brakes released (``robotmode`` RUNNING) and its
    safety status NORMAL (no protective or emergency stop). Returns
    ``{controller_version, polyscope, robot_mode, safety_status, stand_in}``;
    ``stand_in`` is True for ``lfdia ur-sim``. Raises HardwareError naming
    what is wrong.
    """
    version = probe_controller(host, timeout_s=timeout_s)
    info = {"controller_version": list(version), "polyscope": None, "robot_mode": None, "safety_status": None,
            "stand_in": False}
    if version[0] >= 10:  # PolyScope X has no dashboard server: its modes are checked when ur_rtde connects
        return info
    polyscope, mode, safety = dashboard_lines(host, ["PolyscopeVersion", "robotmode", "safetystatus"],
                                              timeout_s=timeout_s)
    info.update(polyscope=polyscope, robot_mode=mode.split(":", 1)[-1].strip(),
                safety_status=safety.split(":", 1)[-1].strip(), stand_in=polyscope.endswith(STAND_IN_MARK))
    if info["robot_mode"] != "RUNNING":
        raise HardwareError(f"the arm at {host} is in robot mode {info['robot_mode']!r}, not RUNNING "
                            "(power it on and release the brakes)")
    if info["safety_status"] != "NORMAL":
        raise HardwareError(f"the arm at {host} has safety status {info['safety_status']!r}, not NORMAL "
                            "(clear the stop on the teach pendant)")
    return info


def stand_in_state(host: str, *, timeout_s: float = 5.0) -> dict | None:
    """The stand-in's own state (``lfdia state``: plant, events, the simulated workpiece), None elsewhere.

    Only ``lfdia ur-sim`` answers this (its PolyscopeVersion ends with
    :data:`STAND_IN_MARK`); a real controller is not asked, and nothing of
    the arm path needs it: it lets a run against the stand-in be judged by
    where the simulated workpiece ended.
    """
    import json

    (polyscope,) = dashboard_lines(host, ["PolyscopeVersion"], timeout_s=timeout_s)
    if not polyscope.endswith(STAND_IN_MARK):
        return None
    (state,) = dashboard_lines(host, ["lfdia state"], timeout_s=timeout_s)
    try:
        return json.loads(state)
    except ValueError as exc:
        raise HardwareError(f"the stand-in at {host} answered 'lfdia state' with no JSON: {state[:80]!r}") from exc


def probe_controller(host: str, *, timeout_s: float = 2.0, script: bool = True) -> tuple:
    """Probe every port ur_rtde will use; returns the controller version or raises HardwareError."""
    version = probe_rtde(host, timeout_s=timeout_s)
    if version[0] < 10:  # PolyScope 5 / CB3: ur_rtde also uses the dashboard
        probe_dashboard(host, timeout_s=timeout_s)
    if script:
        _connect(host, SCRIPT_PORT, timeout_s, "script server").close()
    return version


def _fault_stream():
    """A stream with a file descriptor for faulthandler: stderr, or the process's own when stderr was
    replaced (captured output in a notebook or a test runner has no descriptor)."""
    for stream in (sys.stderr, sys.__stderr__):
        try:
            if stream is not None and stream.fileno() >= 0:
                return stream
        except (AttributeError, OSError, ValueError):
            continue
    raise HardwareError("no stream with a file descriptor for the connection's hang guard (stderr is closed)")


@contextmanager
def hang_guard(timeout_s: float, what: str):
    """End the process with a traceback if the body blocks longer than ``timeout_s`` (GIL held)."""
    faulthandler.dump_traceback_later(timeout_s, exit=True, file=_fault_stream())
    try:
        yield
    except RuntimeError as exc:  # ur_rtde reports failures as std::runtime_error / logic_error
        raise HardwareError(f"{what}: {exc}") from exc
    finally:
        faulthandler.cancel_dump_traceback_later()


@dataclass
class RtdeLink:
    """The three ur_rtde interfaces to one controller (``control``/``io`` may be None)."""

    host: str
    version: tuple
    receive: object
    control: object = None
    io: object = None

    def connected(self) -> bool:
        ok = self.receive.isConnected()
        return bool(ok and (self.control is None or self.control.isConnected()))

    def close(self) -> None:
        for part in (self.control, self.io, self.receive):
            if part is not None:
                try:
                    part.disconnect()
                except RuntimeError:
                    pass


def open_rtde(host: str, *, frequency: float = 500.0, timeout_s: float = 2.0, control: bool = True,
              io: bool = True, construct_timeout_s: float = 20.0, variables=None) -> RtdeLink:
    """Probe ``host`` and open ur_rtde's receive (at ``frequency`` Hz), control and IO interfaces.

    ``variables``: the RTDE output variables the receive interface subscribes to (default: all of them);
    a reader of a few (the 500 Hz sender) costs its receive thread and the controller less with only those.
    """
    try:
        import rtde_control
        import rtde_io
        import rtde_receive
    except ImportError as exc:
        raise HardwareError("the UR RTDE station needs the ur-rtde package: pip install 'lfdia-drake[rtde]'") from exc
    version = probe_controller(host, timeout_s=timeout_s, script=control)
    with hang_guard(construct_timeout_s, f"ur_rtde receive interface to {host}"):
        receive = rtde_receive.RTDEReceiveInterface(host, frequency, list(variables or ()))
    link = RtdeLink(host, version, receive)
    try:
        if control:
            with hang_guard(construct_timeout_s, f"ur_rtde control interface to {host}"):
                link.control = rtde_control.RTDEControlInterface(host, frequency)
        if io:
            with hang_guard(construct_timeout_s, f"ur_rtde IO interface to {host}"):
                link.io = rtde_io.RTDEIOInterface(host)
    except HardwareError:
        link.close()
        raise
    return link
