"""Gripper interface of the hardware station, and the default: a gripper on a UR digital output.

An RG6 (or any gripper wired as open/close) driven through the controller's
tool or standard digital outputs (``RTDEIOInterface.setToolDigitalOut`` /
``setStandardDigitalOut``). Any other driver (an OnRobot Compute Box, a
Robotiq socket, ...) plugs in by implementing :class:`Gripper`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from lfdia_drake.common.errors import HardwareError, InputError


class Gripper(Protocol):
    """What the hardware station needs from a gripper driver."""

    def command(self, opening_m: float) -> None:
        """Request a finger opening (m); called every tick, so send only on change."""

    def state(self) -> tuple[float, float]:
        """(opening m, rate m/s), as well as the driver knows it."""

    def close(self) -> None:
        """Release the driver's resources (not the fingers)."""


@dataclass(frozen=True)
class DigitalOutputMapping:
    """Which output drives the gripper and what its levels mean.

    ``output`` "tool" (tool digital outputs, bits 16-17 of
    ``actual_digital_output_bits``) or "standard" (bits 0-7); ``pin`` its
    number; ``close_level`` the level that closes; ``open_opening_m`` /
    ``closed_opening_m`` the openings the two levels mean (m); a command
    below ``threshold_m`` closes (default 1 cm below fully open: an I/O
    gripper is either open or closing until it grips, so a reproduction's
    "closed on the 8 cm dice" opening of 7.5 cm must close it).
    """

    output: str = "tool"
    pin: int = 0
    close_level: bool = True
    open_opening_m: float = 0.08
    closed_opening_m: float = 0.0
    threshold_m: float | None = None

    def __post_init__(self):
        if self.output not in ("tool", "standard"):
            raise InputError(f"DigitalOutputMapping.output = {self.output!r} must be 'tool' or 'standard'")
        top = 1 if self.output == "tool" else 7
        if not 0 <= self.pin <= top:
            raise InputError(f"DigitalOutputMapping.pin = {self.pin} must be in 0..{top} for {self.output} outputs")
        if not self.open_opening_m > self.closed_opening_m:
            raise InputError(f"DigitalOutputMapping: open_opening_m = {self.open_opening_m} must exceed "
                             f"closed_opening_m = {self.closed_opening_m}")

    @property
    def bit(self) -> int:
        """Bit of the pin in RTDE ``actual_digital_output_bits``."""
        return self.pin + (16 if self.output == "tool" else 0)

    def level_for(self, opening_m: float) -> bool:
        threshold = self.threshold_m
        if threshold is None:
            threshold = self.open_opening_m - 0.01
        close = opening_m < threshold
        return self.close_level if close else not self.close_level

    def opening_for(self, output_bits: int) -> float:
        level = bool(int(output_bits) >> self.bit & 1)
        return self.closed_opening_m if level == self.close_level else self.open_opening_m


class DigitalOutputGripper:
    """:class:`Gripper` on a UR digital output via ``RTDEIOInterface`` (sent on change only).

    ``io`` is an ``rtde_io.RTDEIOInterface``; ``receive`` an
    ``rtde_receive.RTDEReceiveInterface`` whose digital output bits give the
    state (an I/O gripper has no width feedback, so the state is the opening
    the output level means, rate 0).
    """

    def __init__(self, io, receive, mapping: DigitalOutputMapping | None = None):
        self.io, self.receive = io, receive
        self.mapping = mapping or DigitalOutputMapping()
        self._sent = None

    def command(self, opening_m: float) -> None:
        level = self.mapping.level_for(float(opening_m))
        if level == self._sent:
            return
        setter = self.io.setToolDigitalOut if self.mapping.output == "tool" else self.io.setStandardDigitalOut
        if not setter(self.mapping.pin, level):
            raise HardwareError(f"gripper: setting {self.mapping.output} digital output {self.mapping.pin} "
                                f"to {level} failed")
        self._sent = level

    def state(self) -> tuple[float, float]:
        return self.mapping.opening_for(self.receive.getActualDigitalOutputBits()), 0.0

    def close(self) -> None:
        disconnect = getattr(self.io, "disconnect", None)
        if disconnect is not None:
            disconnect()
