"""The RTDE wire format of a UR controller (port 30004), protocol version 2.

Facts from Universal Robots' RTDE guide and from what ``ur_rtde`` sends:
every message is ``uint16 size`` (header included, big-endian), ``uint8
type`` and a payload; data packages start with the ``uint8`` recipe id;
values are big-endian in the order of the recipe. Both sides of the
stand-in use this module: the simulated controller (server) and the
connection probe of the hardware station (client), which speaks the
handshake itself so that a silent peer times out instead of hanging in the
blocking ``ur_rtde`` constructors.
"""

from __future__ import annotations

import functools
import re
import socket
import struct
from dataclasses import dataclass
from enum import IntEnum

from lfdia_drake.common.errors import HardwareError

HEADER = struct.Struct(">HB")
PROTOCOL_VERSION = 2
#: the controller version the stand-in reports (PolyScope 5.15: e-Series, 500 Hz).
CONTROLLER_VERSION = (5, 15, 0, 0)


class Message(IntEnum):
    """RTDE message types (ASCII letters)."""

    REQUEST_PROTOCOL_VERSION = 86  # V
    GET_URCONTROL_VERSION = 118  # v
    TEXT_MESSAGE = 77  # M
    DATA_PACKAGE = 85  # U
    SETUP_OUTPUTS = 79  # O
    SETUP_INPUTS = 73  # I
    START = 83  # S
    PAUSE = 80  # P


#: RTDE type name -> struct format (without byte order).
TYPE_FORMATS = {
    "BOOL": "?", "UINT8": "B", "UINT32": "I", "UINT64": "Q", "INT32": "i", "DOUBLE": "d",
    "VECTOR3D": "3d", "VECTOR6D": "6d", "VECTOR6INT32": "6i", "VECTOR6UINT32": "6I",
}
_VECTOR_SIZES = {"VECTOR3D": 3, "VECTOR6D": 6, "VECTOR6INT32": 6, "VECTOR6UINT32": 6}

_OUTPUTS = {
    "DOUBLE": "timestamp actual_execution_time speed_scaling target_speed_fraction actual_momentum "
              "actual_main_voltage actual_robot_voltage actual_robot_current standard_analog_input0 "
              "standard_analog_input1 standard_analog_output0 standard_analog_output1 payload "
              "tool_analog_input0 tool_analog_input1 tool_output_voltage tool_output_current tool_temperature",
    "VECTOR6D": "target_q target_qd target_qdd target_current target_moment actual_q actual_qd actual_qdd "
                "actual_current actual_current_as_torque actual_moment joint_control_output actual_TCP_pose "
                "actual_TCP_speed actual_TCP_force target_TCP_pose target_TCP_speed joint_temperatures "
                "actual_joint_voltage ft_raw_wrench payload_inertia",
    "VECTOR3D": "actual_tool_accelerometer payload_cog elbow_position elbow_velocity",
    "VECTOR6INT32": "joint_mode",
    "INT32": "robot_mode safety_mode safety_status tool_mode",
    "UINT32": "runtime_state robot_status_bits safety_status_bits output_bit_registers0_to_31 "
              "output_bit_registers32_to_63 speed_slider_mask",
    "UINT64": "actual_digital_input_bits actual_digital_output_bits",
    "UINT8": "tool_output_mode tool_digital_output0_mode tool_digital_output1_mode",
}
_INPUTS = {
    "UINT8": "standard_digital_output_mask standard_digital_output configurable_digital_output_mask "
             "configurable_digital_output tool_digital_output_mask tool_digital_output "
             "standard_analog_output_mask standard_analog_output_type",
    "UINT32": "speed_slider_mask input_bit_registers0_to_31 input_bit_registers32_to_63",
    "DOUBLE": "speed_slider_fraction standard_analog_output_0 standard_analog_output_1",
    "VECTOR6D": "external_force_torque",
}
OUTPUT_TYPES = {name: kind for kind, names in _OUTPUTS.items() for name in names.split()}
INPUT_TYPES = {name: kind for kind, names in _INPUTS.items() for name in names.split()}
_REGISTER = re.compile(r"^(input|output)_(int|double|bit)_register_(\d+)$")
_REGISTER_TYPES = {"int": "INT32", "double": "DOUBLE", "bit": "BOOL"}


def variable_type(name: str, *, direction: str) -> str | None:
    """RTDE type of an output (controller -> client) or input variable, None if unknown.

    General purpose registers 0..47 exist in both directions (bit registers 64..127).
    """
    table = OUTPUT_TYPES if direction == "output" else INPUT_TYPES
    if name in table:
        return table[name]
    m = _REGISTER.fullmatch(name)
    if m and m.group(1) == direction:
        index = int(m.group(3))
        low, high = (64, 127) if m.group(2) == "bit" else (0, 47)
        if low <= index <= high:
            return _REGISTER_TYPES[m.group(2)]
    return None


def pack_message(kind: int, payload: bytes = b"") -> bytes:
    """Header + payload of one RTDE message."""
    return HEADER.pack(HEADER.size + len(payload), int(kind)) + payload


class MessageReader:
    """Reassembles RTDE messages from a byte stream (TCP delivers any split)."""

    def __init__(self):
        self._buffer = bytearray()
        self.pending = []  # complete messages not yet consumed by recv_message

    def feed(self, data: bytes):
        """Add received bytes; returns the list of complete ``(type, payload)`` messages."""
        self._buffer += data
        out = []
        while len(self._buffer) >= HEADER.size:
            size, kind = HEADER.unpack_from(self._buffer)
            if size < HEADER.size:
                raise HardwareError(f"RTDE: malformed message header, size = {size}")
            if len(self._buffer) < size:
                break
            out.append((kind, bytes(self._buffer[HEADER.size:size])))
            del self._buffer[:size]
        return out


@dataclass(frozen=True)
class Recipe:
    """A configured data-package layout: id, variable names and their RTDE types."""

    recipe_id: int
    names: tuple
    types: tuple

    @functools.cached_property
    def layout(self) -> struct.Struct:
        """The package's struct, built once (the stand-in packs one per client every 2 ms)."""
        return struct.Struct(">B" + "".join(TYPE_FORMATS[t] for t in self.types))

    def pack(self, values: dict) -> bytes:
        """Data package payload for ``values`` (name -> scalar or sequence)."""
        flat = [self.recipe_id]
        for name, kind in zip(self.names, self.types):
            v = values[name] if kind != "BOOL" else bool(values.get(name, False))
            if kind in _VECTOR_SIZES:
                flat.extend(v)
            else:
                flat.append(v)
        return self.layout.pack(*flat)

    def unpack(self, payload: bytes) -> dict:
        """name -> value of a data package payload (recipe id byte included)."""
        flat = self.layout.unpack(payload)
        out, i = {}, 1
        for name, kind in zip(self.names, self.types):
            n = _VECTOR_SIZES.get(kind, 1)
            out[name] = tuple(flat[i:i + n]) if n > 1 else flat[i]
            i += n
        return out


def split_names(text: bytes) -> list[str]:
    """Comma-separated variable names (``ur_rtde`` adds a trailing comma)."""
    return [n.strip() for n in text.decode("ascii", "replace").split(",") if n.strip()]


def parse_setup_outputs(payload: bytes):
    """(frequency Hz, names) of a SETUP_OUTPUTS request (protocol v2)."""
    if len(payload) < 8:
        raise HardwareError(f"RTDE: SETUP_OUTPUTS payload of {len(payload)} bytes has no frequency")
    (frequency,) = struct.unpack(">d", payload[:8])
    return frequency, split_names(payload[8:])


def setup_reply(recipe_id: int, types) -> bytes:
    """Payload answering a setup request: recipe id and the comma-separated types."""
    return struct.pack(">B", recipe_id) + ",".join(types).encode("ascii")


def text_message(text: str, *, source: str = "lfdia-ur-sim", level: int = 1) -> bytes:
    """TEXT_MESSAGE payload (v2: length-prefixed message and source, warning level)."""
    msg, src = text.encode()[:255], source.encode()[:255]
    return struct.pack(">B", len(msg)) + msg + struct.pack(">B", len(src)) + src + struct.pack(">B", level)


def recv_message(sock: socket.socket, reader: MessageReader, *, what: str):
    """Block (bounded by the socket's timeout) until one whole message arrives."""
    while not reader.pending:
        try:
            data = sock.recv(4096)
        except socket.timeout as exc:
            raise HardwareError(f"RTDE: no answer to {what} within {sock.gettimeout():.1f} s") from exc
        if not data:
            raise HardwareError(f"RTDE: the controller closed the connection during {what}")
        reader.pending.extend(reader.feed(data))
    return reader.pending.pop(0)
