"""Socket side of the simulated UR controller: RTDE (30004), dashboard (29999), script (30003).

One thread per listening socket accepts; one thread per connection reads.
The controller tick thread sends RTDE output packages with
:meth:`RtdeConnection.send_outputs` without blocking (a client that stops
reading is dropped once 64 kB are queued). All shared state is reached
through the owner's lock (``sim.lock``).
"""

from __future__ import annotations

import select
import socket
import struct
import threading

import numpy as np

from lfdia_drake.common.errors import HardwareError
from lfdia_drake.hardware.rtde_wire import (CONTROLLER_VERSION, PROTOCOL_VERSION, Message, MessageReader, Recipe,
                                            pack_message, parse_setup_outputs, setup_reply, split_names,
                                            variable_type)
from lfdia_drake.hardware.ur_dashboard import WELCOME, dashboard_reply

#: the ports ur_rtde connects to (all hard-coded in ur_rtde 1.6)
UR_PORTS = {"rtde": 30004, "dashboard": 29999, "script": 30003}
_MAX_QUEUED = 65536


def listen(host: str, port: int) -> socket.socket:
    """A listening TCP socket on host:port, or HardwareError naming the address."""
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        s.bind((host, port))
    except OSError as exc:
        s.close()
        raise HardwareError(f"ur-sim: cannot listen on {host}:{port}: {exc.strerror}") from exc
    s.listen(8)
    s.settimeout(0.2)
    return s


def accept_loop(server: socket.socket, handler, stop: threading.Event, name: str, refuse=None) -> None:
    """Accept until ``stop``; each connection is served by ``handler(conn)`` in its own thread.

    While ``refuse()`` is true a connection is closed at once (a link that is down).
    """
    while not stop.is_set():
        try:
            conn, _ = server.accept()
        except socket.timeout:
            continue
        except OSError:
            return
        if refuse is not None and refuse():
            conn.close()
            continue
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.settimeout(None)
        threading.Thread(target=handler, args=(conn,), name=f"ur-sim-{name}", daemon=True).start()
    server.close()


class RtdeConnection:
    """One RTDE client: its recipes, its output frequency, and its send queue."""

    def __init__(self, sim, conn: socket.socket):
        self.sim, self.conn = sim, conn
        self.outputs: Recipe | None = None
        self.frequency = 0.0
        self.next_due = None
        self.inputs: dict[int, Recipe] = {}
        self.started = False
        self.claims_commands = False  # has a recipe writing the control script's command register
        self._queue = b""
        self._lock = threading.Lock()
        self._read_lock = threading.Lock()
        self._reader = MessageReader()
        self._eof = False
        self.closed = False

    def serve(self) -> None:
        """Reader thread: wait for data, then :meth:`poll` (the tick thread polls too)."""
        try:
            while not self.closed and not self._eof:
                readable, _, _ = select.select([self.conn], [], [], 0.1)
                if readable:
                    self.poll()
        except (OSError, ValueError) as exc:
            self.sim.log(f"RTDE connection error: {exc}")
        finally:
            self.close()
            self.sim.rtde_closed(self)

    def poll(self) -> None:
        """Handle every message already received, without blocking.

        The controller tick calls this before each cycle, so input packages
        (the command register, the watchdog kick) are applied at cycle start
        even when the reader thread is starved of CPU.
        """
        if self.closed or not self._read_lock.acquire(blocking=False):
            return
        try:
            while True:
                try:
                    data = self.conn.recv(65536, socket.MSG_DONTWAIT)
                except BlockingIOError:
                    return
                if not data:
                    self._eof = True
                    return
                for kind, payload in self._reader.feed(data):
                    self._handle(kind, payload)
        except (OSError, HardwareError, struct.error) as exc:
            self.sim.log(f"RTDE connection error: {exc}")
            self._eof = True
        finally:
            self._read_lock.release()

    def _reply(self, kind: int, payload: bytes) -> None:
        self._send(pack_message(kind, payload), block=True)

    def _handle(self, kind: int, payload: bytes) -> None:
        if kind == Message.DATA_PACKAGE:
            recipe = self.inputs.get(payload[0]) if payload else None
            if recipe is None:
                self.sim.log(f"RTDE: data package for unknown input recipe {payload[:1].hex()}")
                return
            with self.sim.lock:
                self.sim.controller.write_inputs(recipe.unpack(payload))
        elif kind == Message.REQUEST_PROTOCOL_VERSION:
            (version,) = struct.unpack(">H", payload[:2])
            self._reply(kind, struct.pack(">B", 1 if version in (1, PROTOCOL_VERSION) else 0))
        elif kind == Message.GET_URCONTROL_VERSION:
            self._reply(kind, struct.pack(">IIII", *CONTROLLER_VERSION))
        elif kind == Message.SETUP_OUTPUTS:
            frequency, names = parse_setup_outputs(payload)
            types = [variable_type(n, direction="output") or "NOT_FOUND" for n in names]
            ok = "NOT_FOUND" not in types and 0.0 < frequency <= 500.0
            if ok:
                self.outputs, self.frequency = Recipe(1, tuple(names), tuple(types)), frequency
            self._reply(kind, setup_reply(1 if ok else 0, types))
        elif kind == Message.SETUP_INPUTS:
            names = split_names(payload)
            types = [variable_type(n, direction="input") or "NOT_FOUND" for n in names]
            taken = self.sim.inputs_in_use(self)
            types = ["IN_USE" if t != "NOT_FOUND" and n in taken else t for n, t in zip(names, types)]
            if "IN_USE" in types:  # a controller refuses inputs another client's recipe writes
                self.sim.log(f"RTDE: input recipe refused, in use by another client: "
                             f"{[n for n, t in zip(names, types) if t == 'IN_USE']}")
            recipe_id = 0
            if "NOT_FOUND" not in types and "IN_USE" not in types:
                recipe_id = len(self.inputs) + 1
                self.inputs[recipe_id] = Recipe(recipe_id, tuple(names), tuple(types))
                self.claims_commands |= "input_int_register_0" in names or "input_int_register_24" in names
            self._reply(kind, setup_reply(recipe_id, types))
        elif kind == Message.START:
            self.started = self.outputs is not None or bool(self.inputs)
            self._reply(kind, struct.pack(">B", 1 if self.started else 0))
        elif kind == Message.PAUSE:
            self.started = False
            self._reply(kind, struct.pack(">B", 1))
        else:
            self.sim.log(f"RTDE: ignored message type {kind}")

    def input_names(self) -> set:
        """The input variables this client's recipes write."""
        return {n for r in self.inputs.values() for n in r.names}

    def send_outputs(self, values: dict, t: float) -> None:
        """Queue this cycle's output package if it is due at controller time ``t`` (tick thread).

        Due times are multiples of 1/frequency on the controller clock; after a
        late (catch-up) tick the package goes out at that cycle and the next
        one stays on the grid.
        """
        if not self.started or self.outputs is None or self.closed:
            return
        period = 1.0 / self.frequency
        if self.next_due is None:
            self.next_due = t
        if t + 1e-9 < self.next_due:
            return
        self.next_due = (np.floor(t / period + 1e-6) + 1.0) * period
        self._send(pack_message(Message.DATA_PACKAGE, self.outputs.pack(values)), block=False)

    def _send(self, data: bytes, *, block: bool) -> None:
        """Queue and send; replies block, output packages never do (one queue keeps the order)."""
        with self._lock:
            self._queue += data
            try:
                if block:
                    self.conn.sendall(self._queue)
                    self._queue = b""
                else:
                    sent = self.conn.send(self._queue, socket.MSG_DONTWAIT)
                    self._queue = self._queue[sent:]
            except BlockingIOError:
                pass
            except OSError:
                self.close()
                return
        if len(self._queue) > _MAX_QUEUED:
            self.sim.log("RTDE: client not reading its output packages, dropping it")
            self.close()

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            try:
                self.conn.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            self.conn.close()


#: Longest dashboard command line, bytes (the real ones are a few dozen characters).
MAX_DASHBOARD_LINE = 4096
#: Largest URScript program the script port keeps before its final ``end``, bytes.
MAX_SCRIPT_BYTES = 1 << 20


def serve_dashboard(sim, conn: socket.socket) -> None:
    """Dashboard line protocol; lines starting with ``lfdia`` are the stand-in's test hooks."""
    try:
        conn.sendall((WELCOME + "\n").encode())
        buffer = b""
        while True:
            data = conn.recv(4096)
            if not data:
                return
            buffer += data
            if b"\n" not in buffer and len(buffer) > MAX_DASHBOARD_LINE:
                # a real controller reads lines too; a client that never ends one does not get our memory
                conn.sendall(f"error: line longer than {MAX_DASHBOARD_LINE} bytes (MAX_DASHBOARD_LINE); "
                             "closing\n".encode())
                return
            while b"\n" in buffer:
                raw, buffer = buffer.split(b"\n", 1)
                if len(raw) > MAX_DASHBOARD_LINE:
                    conn.sendall(f"error: line longer than {MAX_DASHBOARD_LINE} bytes (MAX_DASHBOARD_LINE); "
                                 "closing\n".encode())
                    return
                line = raw.decode("utf-8", "replace").strip()
                if not line:
                    continue
                if line.lower().startswith("lfdia"):
                    reply = sim.admin(line[5:].strip())
                else:
                    with sim.lock:
                        reply = dashboard_reply(line, sim.controller, sim.dashboard)
                conn.sendall((reply + "\n").encode())
    except OSError:
        return
    finally:
        conn.close()


def serve_script(sim, conn: socket.socket) -> None:
    """Script port: a complete program (``def ...`` up to its final ``end``) starts it."""
    owner = False
    buffer = ""
    try:
        while True:
            data = conn.recv(65536)
            if not data:
                break
            buffer += data.decode("utf-8", "replace")
            if len(buffer) > MAX_SCRIPT_BYTES:  # a program that never ends with "end" is not kept in memory
                break
            if buffer.lstrip().startswith("def ") and buffer.rstrip().endswith("end"):
                with sim.lock:
                    started = sim.controller.upload_program(buffer)
                owner = owner or started
                if started:
                    sim.script_owner = conn
                buffer = ""
    except OSError:
        pass
    finally:
        with sim.lock:
            if owner and sim.script_owner is conn:
                sim.controller.stop_program("script connection closed")
        conn.close()
