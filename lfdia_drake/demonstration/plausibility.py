"""Is this a demonstration of a human hand at a workbench, in SI units?

A file can be well-formed and still unusable: positions in millimetres, times
in milliseconds, three rows, a device that never moves. These checks look
for what a demonstration of bench-top assembly must look like and name the
likely cause. ``lfdia inspect-demo`` prints them as warnings; learning
refuses a demonstration that fails one unless told to go on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lfdia_drake.demonstration.container import DEVICE

#: Limits of a bench-top demonstration by a person, SI units.
MAX_EXTENT_M = 3.0          # a workbench and an arm's reach fit in a 3 m box
MAX_DISTANCE_M = 10.0       # from the world origin of the scene
MAX_HAND_SPEED_M_S = 4.0    # fast human hand motions stay below this
MIN_RATE_HZ = 10.0          # motion capture for LfD runs at 30 Hz or more
MAX_RATE_HZ = 10_000.0
MIN_MOTION_M = 0.01         # the device must move at least this far
MIN_SAMPLES = 10
MAX_TRACKING_GAP_S = 0.5    # longer without a sample: the motion in between is unknown, not slow


@dataclass(frozen=True)
class Implausibility:
    """One failed check: ``check`` (a short key), the ``message`` naming the value and likely cause."""

    check: str
    message: str


def _largest_extent(demo) -> float:
    return max(float(np.ptp(b.positions, axis=0).max()) for b in demo.bodies.values())


def check_plausibility(demo) -> list:
    """Failed checks of ``demo`` as a list of :class:`Implausibility` (empty when plausible)."""
    out = []
    n = demo.n_samples
    if n < MIN_SAMPLES:
        out.append(Implausibility("samples", f"only {n} samples; a demonstration needs at least {MIN_SAMPLES}"))
    if n >= 2:
        rate = demo.sample_rate
        if rate < MIN_RATE_HZ:
            hint = "; times look like milliseconds" if 10.0 <= 1.0 / rate <= 1000.0 else ""
            out.append(Implausibility("rate", f"sample rate {rate:.3g} Hz is below {MIN_RATE_HZ:g} Hz "
                                              f"(median step {1.0 / rate:.3g} s){hint}"))
        elif rate > MAX_RATE_HZ:
            out.append(Implausibility("rate", f"sample rate {rate:.3g} Hz is above {MAX_RATE_HZ:g} Hz; "
                                              f"times look like they are not in seconds"))
        dt = np.diff(demo.t)
        k = int(np.argmax(dt))
        if dt[k] > MAX_TRACKING_GAP_S:
            # learning would interpolate across it: a 10 s gap became an 18.7 s skill
            out.append(Implausibility("gap", f"no sample for {dt[k]:.3g} s after t = {demo.t[k]:.3f} s, more than "
                                             f"MAX_TRACKING_GAP_S = {MAX_TRACKING_GAP_S:g} s (tracking lost?)"))
    extent = _largest_extent(demo)
    far = max(float(np.abs(b.positions).max()) for b in demo.bodies.values())
    if extent > MAX_EXTENT_M or far > MAX_DISTANCE_M:
        hint = "; positions look like millimetres" if 100.0 <= max(extent, far) <= 1e5 else ""
        out.append(Implausibility("extent", f"tracked bodies span {extent:.4g} m and reach {far:.4g} m from the "
                                            f"origin (a bench-top task fits in {MAX_EXTENT_M:g} m){hint}"))
    if DEVICE in demo.bodies and n >= 2:
        p = demo.bodies[DEVICE].positions
        moved = float(np.linalg.norm(p - p[0], axis=1).max())
        if moved < MIN_MOTION_M:
            out.append(Implausibility("motion", f"the device moves at most {moved * 1e3:.3g} mm from its start: "
                                                f"no motion to learn"))
        dt = np.diff(demo.t)
        speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / dt
        # a robust peak: the 99th percentile, so one tracker glitch does not decide
        peak = float(np.percentile(speed, 99)) if len(speed) else 0.0
        if peak > MAX_HAND_SPEED_M_S and not any(c.check in ("extent", "rate") for c in out):
            out.append(Implausibility("speed", f"device speed reaches {peak:.3g} m/s (99th percentile), above a "
                                               f"hand's {MAX_HAND_SPEED_M_S:g} m/s; check units and time stamps"))
    return out
