"""Coverage and failure classes of a saved HAP map (``lfdia hap-report``), without the scenario."""

from __future__ import annotations

import numpy as np

from lfdia_drake.hap.bounds import neighbour_jumps
from lfdia_drake.hap.map import REPRODUCIBLE, STATUS_NAMES
from lfdia_drake.hap.storage import read_meta
from lfdia_drake.hap.task_space import HapTaskSpace
from lfdia_drake.hap.worker import CLEARANCE_HORIZON_M

REPORT_SCHEMA = {"name": "lfdia-hap-report", "version": 2}
DIRECTIONS_REPORT_SCHEMA = {"name": "lfdia-hap-directions-report", "version": 1}


def map_report(path) -> dict:
    """The JSON-ready summary of the map file at ``path``.

    Keys: ``schema``, ``scenario``, ``poses``, ``reachable`` (poses with a
    collision-free IK branch), ``subspace_sizes`` (descending),
    ``r_star_size``, ``classes`` (counts of ``unreachable``, ``collision``,
    ``configuration_change``), ``reproducible``, ``build_time_s``,
    ``eps_rad``, ``parameters``, ``dynamic_objects`` (names);
    measured on the stored R* configurations: ``min_clearance_m`` (smallest
    signed distance of an R* configuration to the static scene, m; None if
    R* is empty or every clearance exceeds ``clearance_horizon_m``, the
    depth of the query), ``clearance_margin_m``, ``eps_scope``,
    ``max_neighbour_jump_rad`` (largest L-inf joint jump, rad, between R*
    poses of the same orientation within the ball radius; None without such
    pairs) and ``neighbour_jumps`` (per orientation and across orientations,
    :func:`.bounds.neighbour_jumps`).

    A multi-direction file (``lfdia-hap-directions``) gives ``schema``,
    ``scenario`` and ``directions``: per task space its ``name``,
    ``direction`` (unit tool z axis, W) and ``report`` (the dict above).
    """
    from lfdia_drake.hap.directions import SCHEMA as DIRECTIONS
    from lfdia_drake.hap.directions import _meta, _schema_name
    from lfdia_drake.hap.storage import parse_map_arrays, read_npz

    arrays = read_npz(path)
    top = _meta(arrays, path) if _schema_name(arrays, path) == DIRECTIONS["name"] else {}
    if top.get("schema") == DIRECTIONS:
        out = []
        for k, (name, d) in enumerate(zip(top["names"], top["directions"])):
            part = {key[len(f"d{k}/"):]: v for key, v in arrays.items() if key.startswith(f"d{k}/")}
            out.append({"name": name, "direction": d,
                        "report": _report(*parse_map_arrays(part, path, part=f"'{name}'"), path)})
        return {"schema": DIRECTIONS_REPORT_SCHEMA, "scenario": top["scenario"], "directions": out}
    return _report(*read_meta(path), path)


def _report(meta, a, path) -> dict:
    status = a.get("status")
    if status is None:
        from lfdia_drake.common.errors import SchemaError

        raise SchemaError(f"{path}: HAP map lacks 'status'")
    counts = {STATUS_NAMES[k]: int(np.count_nonzero(status == k)) for k in STATUS_NAMES}
    params = meta["parameters"]
    members = status == REPRODUCIBLE
    ts = HapTaskSpace(positions=a["positions"], quaternions=a["quaternions"], frame=meta["frame"])
    jumps = neighbour_jumps(ts.positions, ts.orientation_labels(), a["configurations"], members,
                            radius=float(params["ball_radius_m"]), eps=float(params["eps_rad"]),
                            quaternions=ts.quaternions)
    clearance = a["clearance"][members]
    return {
        "schema": REPORT_SCHEMA,
        "scenario": meta["scenario"],
        "poses": int(len(status)),
        "reachable": int(np.count_nonzero(a["free"].any(axis=1))),
        "subspace_sizes": sorted((int(x) for x in meta["subspace_sizes"]), reverse=True),
        "r_star_size": counts["reproducible"],
        "reproducible": counts["reproducible"],
        "classes": {k: counts[k] for k in ("unreachable", "collision", "configuration_change")},
        "build_time_s": float(meta["build_time_s"]),
        "eps_rad": float(meta["parameters"]["eps_rad"]),
        "parameters": meta["parameters"],
        "dynamic_objects": [o["name"] for o in meta.get("dynamic_objects", [])],
        "clearance_margin_m": float(params["clearance_margin_m"]),
        "min_clearance_m": float(clearance.min()) if len(clearance) and np.isfinite(clearance.min()) else None,
        "clearance_horizon_m": CLEARANCE_HORIZON_M,
        "eps_scope": params["eps_scope"],
        "max_neighbour_jump_rad": jumps["max_neighbour_jump_rad"],
        "neighbour_jumps": jumps,
    }


def format_report(r: dict) -> str:
    """Human-readable lines of :func:`map_report`'s dict."""
    if "directions" in r:
        parts = [f"HAP maps of scenario '{r['scenario']}': {len(r['directions'])} nominal directions"]
        for d in r["directions"]:
            v = ", ".join(f"{x:.3f}" for x in d["direction"])
            parts.append(f"direction '{d['name']}' (tool z [{v}]):\n" + format_report(d["report"]))
        return "\n".join(parts)
    n = r["poses"]

    def pct(k):
        return f"{k:5d} ({100.0 * k / n:5.1f} %)"

    lines = [
        f"HAP map of scenario '{r['scenario']}': {n} poses, eps = {r['eps_rad']} rad, built in {r['build_time_s']:.2f} s",
        f"  reachable without collision {pct(r['reachable'])}",
        f"  R* (reproducible)           {pct(r['r_star_size'])}",
        f"  unreachable                 {pct(r['classes']['unreachable'])}",
        f"  collision                   {pct(r['classes']['collision'])}",
        f"  configuration change        {pct(r['classes']['configuration_change'])}",
        f"  subspace sizes              {', '.join(map(str, r['subspace_sizes']))}",
        f"  R* min clearance            {_mm(r['min_clearance_m'])} (margin {1e3 * r['clearance_margin_m']:.1f} mm)",
        f"  R* max neighbour jump       {_rad(r['max_neighbour_jump_rad'])} same orientation "
        f"(eps on {r['eps_scope'].replace('_', ' ')} pairs; "
        f"{r['neighbour_jumps']['pairs_over_eps']} of {r['neighbour_jumps']['neighbour_pairs']} pairs over eps)",
    ]
    if r["dynamic_objects"]:
        lines.append(f"  dynamic objects             {', '.join(r['dynamic_objects'])}")
    return "\n".join(lines)


def _mm(x) -> str:
    if x is None:
        return f"> {1e3 * CLEARANCE_HORIZON_M:.0f} mm or R* empty"
    return f"{1e3 * x:.2f} mm"


def _rad(x) -> str:
    return "-" if x is None else f"{x:.3f} rad"
