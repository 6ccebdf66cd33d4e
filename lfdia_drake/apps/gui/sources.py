"""Live pose sources of the guidance view: Meshcat sliders and an LCM tracker bridge.

Both answer ``pose(t) -> (p (3,) m, q (4,) wxyz)`` and ``objects(t) ->
{name: (p, q)}`` like :class:`lfdia_drake.guidance.poses.Playback`.

Tracker bridge message (LCM): Drake's ``drake.lcmt_viewer_draw``, which
ships with pydrake, one message per tracker frame on one channel
(default ``LFDIA_TRACKER``):

- ``timestamp``: int64, tracker time in ms;
- ``num_links``: number of tracked bodies;
- ``link_name[i]``: body name; ``"device"`` (required for guidance),
  ``"workpiece"``, ``"assembly_point"`` or a dynamic object's name;
- ``robot_num[i]``: 0 (unused);
- ``position[i]``: float[3], position of the body frame in W, m;
- ``quaternion[i]``: float[4], (w, x, y, z), orientation in W.

:func:`encode_tracker_message` writes this layout (for bridges and tests); both
live in :mod:`lfdia_drake.common.tracker_message`, which the tracked-pose system
of the closed loop shares.
"""

from __future__ import annotations

import numpy as np

from lfdia_drake.common.errors import InputError
from lfdia_drake.common.tracker_message import decode_tracker_message, encode_tracker_message  # noqa: F401
from lfdia_drake.guidance.poses import SLIDERS, pose_from_sliders, sliders_from_pose

DEFAULT_CHANNEL = "LFDIA_TRACKER"
SLIDER_PREFIX = "device "


#: Keyboard teleoperation: (decrease, increase) key codes per slider, as in a game's WASD layout.
KEYS = {"x": ("KeyS", "KeyW"), "y": ("KeyD", "KeyA"), "z": ("KeyF", "KeyR"),
        "roll": ("KeyJ", "KeyL"), "pitch": ("KeyK", "KeyI"), "yaw": ("KeyU", "KeyO")}


class SliderSource:
    """Device teleoperated with six Meshcat sliders (x, y, z in m; roll, pitch, yaw in rad).

    The keyboard moves them too (:data:`KEYS`: W/S x, A/D y, R/F z, L/J roll,
    I/K pitch, O/U yaw), by 5 mm or 0.02 rad per key press.
    """

    def __init__(self, meshcat, start_pose: tuple):
        self.meshcat = meshcat
        start = sliders_from_pose(*start_pose)
        for name, lo, hi in SLIDERS:
            step = 0.005 if name in ("x", "y", "z") else 0.02
            meshcat.AddSlider(SLIDER_PREFIX + name, lo, hi, step, float(np.clip(start[name], lo, hi)), *KEYS[name])

    def pose(self, t: float) -> tuple:
        return pose_from_sliders(*(self.meshcat.GetSliderValue(SLIDER_PREFIX + n) for n, _, _ in SLIDERS))

    def objects(self, t: float) -> dict:
        return {}

    def gripper(self, t: float):
        return None


class LcmSource:
    """Latest tracker poses received on an LCM channel (see the module docstring).

    ``url`` is the LCM URL (default: LCM's default; tests use
    ``udpm://239.255.76.67:PORT?ttl=0``). Until the first message with a
    ``device`` arrives, ``pose`` returns ``fallback``.
    """

    def __init__(self, channel: str = DEFAULT_CHANNEL, *, url: str | None = None, fallback: tuple | None = None):
        from lfdia_drake.common.lcm_links import open_lcm

        self.lcm = open_lcm(url)
        self.channel = channel
        self.latest: dict = {}
        self.timestamp_ms: int | None = None
        self.messages = 0
        self.fallback = fallback
        self.lcm.Subscribe(channel, self._handle)

    def _handle(self, data: bytes) -> None:
        self.timestamp_ms, poses = decode_tracker_message(data)
        self.latest.update(poses)
        self.messages += 1

    def poll(self, timeout_ms: int = 0) -> int:
        """Handle pending messages; returns how many were handled."""
        return self.lcm.HandleSubscriptions(timeout_ms)

    def pose(self, t: float) -> tuple:
        self.poll()
        if "device" not in self.latest:
            if self.fallback is None:
                raise InputError(f"no 'device' pose received on LCM channel {self.channel} yet")
            return self.fallback
        return self.latest["device"]

    def objects(self, t: float) -> dict:
        return {k: v for k, v in self.latest.items() if k != "device"}

    def gripper(self, t: float):
        return None
