"""Meshcat on localhost and self-contained HTML replays of simulated runs.

A replay is Drake's Meshcat recording (``Meshcat.StartRecording`` ...
``PublishRecording``) saved with ``Meshcat.StaticHtml()``: one HTML file
(about 2 MB) that plays the run in any browser without a server.
"""

from __future__ import annotations

from pathlib import Path

from lfdia_drake.common.errors import InputError
from lfdia_drake.common.atomic_io import atomic_write_text


def start_meshcat(*, port: int | None = None, announce: bool = True):
    """A Meshcat server bound to localhost only (port: first free from 7000).

    Drake logs its URL at INFO (``Meshcat listening for connections at
    ...``); ``announce=False`` keeps that line back, for batch jobs whose
    server only records a replay and dies with the job (issue 24)."""
    from pydrake.geometry import Meshcat, MeshcatParams

    if announce:
        return Meshcat(MeshcatParams(host="localhost", port=port))
    import logging

    logger = logging.getLogger("drake")  # pydrake forwards Drake's log here
    level = logger.level
    logger.setLevel(logging.WARNING)
    try:
        return Meshcat(MeshcatParams(host="localhost", port=port))
    finally:
        logger.setLevel(level)


def frame_bench(meshcat, *, camera=(1.3, -0.9, 0.8), target=(0.35, 0.0, 0.1)) -> None:
    """Point the camera (position ``camera``, m, in W) at the bench around ``target``."""
    meshcat.SetCameraPose(camera_in_world=list(camera), target_in_world=list(target))


def write_static_html(meshcat, path) -> Path:
    """Write ``meshcat``'s current scene and animation as one HTML file, atomically."""
    return atomic_write_text(Path(path), meshcat.StaticHtml())


def simulate_and_record(simulator, meshcat, *, until: float, html_path, frames_per_second: float = 32.0) -> Path:
    """Advance ``simulator`` to time ``until`` (s) while recording; save the replay.

    The simulated diagram must publish to ``meshcat`` (e.g. a station made
    with ``MakeStation(scenario, meshcat=meshcat)``). The recording starts
    at the simulator's current time; the HTML file is written atomically
    and its path returned.
    """
    if until < simulator.get_context().get_time():
        raise InputError(f"until = {until} s lies before the simulator's time {simulator.get_context().get_time()} s")
    meshcat.StartRecording(frames_per_second=frames_per_second, set_visualizations_while_recording=False)
    try:
        simulator.AdvanceTo(until)
    finally:
        meshcat.StopRecording()
    meshcat.PublishRecording()
    return write_static_html(meshcat, html_path)
