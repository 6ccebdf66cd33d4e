"""``lfdia gui``: the guidance view and operator interface in the browser (issue 12).

``lfdia gui --scenario NAME_OR_FILE [--map MAP.npz] [--source
csv:FILE|sliders|lcm:CHANNEL] [--data DIR] [--host H] [--port N] [--duration S]
[--scene-from SHAPES.yaml]``
serves the interface through the GUI's front (``apps/gui/front.py``, on
``--host``, loopback by default) and prints its URL, which holds a token
made at this start; Meshcat itself stays on localhost, and the app reads
its buttons and sliders only from the page the front let in (right token,
its own Origin). Without ``--map`` the map is built (with progress);
without ``--source`` the device starts pointing down over the middle of
the task space and is moved with sliders.
"""

from __future__ import annotations

import sys
from pathlib import Path

from lfdia_drake.common.errors import InputError


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "gui", help="guided demonstration and the LfD-IA operator interface in Meshcat",
        description="Serve the guidance view and the LfD-IA operator interface in Meshcat on localhost and print "
                    "its URL: the demonstrator's device shown against the HAP map of reproducible motions "
                    "(built now unless --map is given), recording demonstrations into --data, learning and "
                    "reproducing them on the simulated UR5e (or the arm with --robot-ip). Runs until Ctrl-C "
                    "or --duration.")
    p.add_argument("--scenario", required=True,
                   help="built-in scenario name or scenario YAML file (needs a task_space or task_spaces)")
    p.add_argument("--map", type=Path, help="saved HAP map (.npz); default: build it now")
    p.add_argument("--source", default="sliders", help="device pose source: sliders (default), csv:FILE, lcm:CHANNEL")
    p.add_argument("--lcm-url", help="LCM URL for --source lcm: (default: LCM's default)")
    p.add_argument("--data", type=Path, default=Path("lfdia_data"), help="folder of the series/task folders")
    p.add_argument("--host", default="127.0.0.1",
                   help="address the interface's page is served on (default 127.0.0.1, this machine only)")
    p.add_argument("--port", type=int, help="port of the interface's page (default: first free from 7000)")
    p.add_argument("--rate", type=float, default=30.0, help="refresh rate, Hz (default 30)")
    p.add_argument("--duration", type=float, help="stop after this many seconds (default: until Ctrl-C)")
    p.add_argument("--gains", type=Path, help="field gains YAML for Reproduce (as `lfdia reproduce --gains`)")
    p.add_argument("--robot-ip", help="the UR controller for the Hardware backend (or an `lfdia ur-sim` address)")
    p.add_argument("--scene-from", type=Path, metavar="SHAPES.yaml",
                   help="the scene from `lfdia fit-scene`: its superquadrics replace the scenario's obstacles by "
                        "name for Reproduce (a split object's parts together), and a dynamic object of the same "
                        "name becomes the primitive of its kind holding the fitted shape, in the map (by its "
                        "dynamic update), the view and the tracker's moves")
    p.set_defaults(func=gui_command)


def load_scenario_arg(text: str):
    from lfdia_drake.robot.scenario import builtin_scenarios, load_builtin_scenario, load_scenario

    if text in builtin_scenarios():
        return load_builtin_scenario(text)
    if Path(text).is_file():
        return load_scenario(text)
    raise InputError(f"--scenario {text!r}: neither a built-in scenario ({', '.join(builtin_scenarios())}) nor a file")


def load_or_build_map(scenario, map_path):
    """The HAP map of ``map_path``, or one built now for the scenario (with progress)."""
    from lfdia_drake.common.progress import StageProgress
    from lfdia_drake.hap import build_hap_map
    from lfdia_drake.hap.directions import build_direction_maps, load_map_file

    if map_path is not None:
        return load_map_file(map_path, scenario=scenario)
    report = StageProgress("map")
    try:
        if scenario.task_spaces:  # one map and R* per nominal direction
            return build_direction_maps(scenario, progress=report)
        return build_hap_map(scenario, progress=report)
    finally:
        report.close()


def make_source(text: str, *, meshcat, start, lcm_url=None):
    from lfdia_drake.apps.gui.sources import LcmSource, SliderSource

    if text == "sliders":
        return SliderSource(meshcat, start)
    kind, _, arg = text.partition(":")
    if kind == "csv" and arg:
        from lfdia_drake.demonstration import read_demonstration
        from lfdia_drake.guidance.poses import Playback

        return Playback(read_demonstration(arg))
    if kind == "lcm" and arg:
        return LcmSource(arg, url=lcm_url, fallback=start)
    raise InputError(f"--source {text!r}: expected sliders, csv:FILE or lcm:CHANNEL")


def quiet_meshcat(host: str):
    """A Meshcat on ``host`` (any free port) without its "listening at" line: its own page is not the operator's."""
    import logging

    from pydrake.geometry import Meshcat, MeshcatParams

    log = logging.getLogger("drake")
    level = log.level
    log.setLevel(logging.WARNING)
    try:
        return Meshcat(MeshcatParams(host=host, port=0))
    finally:
        log.setLevel(level)


def with_fitted_scene(scenario, fitted, hap_map):
    """The scenario with the fitted obstacles (for Reproduce) and dynamic objects (for the map, the view and
    the tracker's moves); the map built for the scenario as written takes the fitted objects by its dynamic
    update (thesis Section 3.3), as it takes a tracked object's move."""
    from lfdia_drake.apps.fit_scene_job import scenario_with_fitted_dynamic_objects, scenario_with_fitted_shapes

    scenario, replaced = scenario_with_fitted_dynamic_objects(scenario_with_fitted_shapes(scenario, fitted), fitted)
    for obj in replaced:
        if obj.enabled:
            print(f"map: dynamic update with the fitted {obj.name} ({obj.shape} {[round(v, 4) for v in obj.size]} m)",
                  flush=True)
            hap_map.set_dynamic_object(obj)
    return scenario


def gui_command(args) -> int:
    from lfdia_drake.apps.gui.app import GuiApp, voxel_map_of
    from lfdia_drake.apps.gui.front import GuardedControls, GuiFront, check_host, is_loopback
    from lfdia_drake.guidance.poses import start_pose

    from lfdia_drake.robot.scenario import primary_task_space

    scenario = load_scenario_arg(args.scenario)
    if primary_task_space(scenario) is None:
        raise InputError(f"--scenario {args.scenario}: the scenario has no task_space or task_spaces")
    fitted = None
    if getattr(args, "scene_from", None) is not None:  # read before any long work: a bad file fails at once
        from lfdia_drake.perception.scene_fit import read_shapes

        fitted = read_shapes(args.scene_from)
    check_host(args.host)
    if args.port is not None and not 0 <= args.port <= 65535:
        raise InputError(f"--port {args.port}: not a TCP port (0 to 65535)")
    # Meshcat on loopback only (the front's address when that is loopback: one address per session)
    meshcat = quiet_meshcat(args.host if is_loopback(args.host) else "127.0.0.1")
    with GuiFront(meshcat.web_url(), host=args.host, port=args.port) as front:  # a busy port fails before the map
        hap_map = load_or_build_map(scenario, args.map)  # the map belongs to the scenario as written
        if fitted is not None:
            scenario = with_fitted_scene(scenario, fitted, hap_map)
        controls = GuardedControls(meshcat, front.records)
        voxels = voxel_map_of(hap_map, size=primary_task_space(scenario).step)
        source = make_source(args.source, meshcat=controls, start=start_pose(voxels.centres, voxels.size),
                             lcm_url=args.lcm_url)
        from lfdia_drake.cli.reproduce_commands import load_gains

        app = GuiApp(controls, scenario=scenario, hap_map=hap_map, source=source, data_root=args.data,
                     gains=load_gains(args.gains), robot_ip=args.robot_ip)
        app.step()  # the first frame is drawn before the URL is given out
        print(f"LfD-IA interface: {front.url}", flush=True)
        app.run(rate_hz=args.rate, duration_s=args.duration)
    return 0
