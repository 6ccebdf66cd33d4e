"""Run status shared by the control systems' ``status`` ports.

One polarity for every system: :data:`RunStatus.HALTED` is 0, so a status
read as a float is "running or finished" exactly when it is above 0.5 (a
stopped motion generator stops the sequence through that test).
"""

from __future__ import annotations

from enum import IntEnum


class RunStatus(IntEnum):
    """``HALTED`` (0): stopped (a latched stop, or the sequence stopped by one);
    ``RUNNING`` (1); ``DONE`` (2): the skill sequence finished."""

    HALTED = 0
    RUNNING = 1
    DONE = 2
