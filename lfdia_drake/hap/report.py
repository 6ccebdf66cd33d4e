"""Coverage and failure classes of a saved HAP map (``lfdia hap-report``), without the scenario."""

from __future__ import annotations

import numpy as np

from lfdia_drake.hap.map import STATUS_NAMES
from lfdia_drake.hap.storage import read_meta

REPORT_SCHEMA = {"name": "lfdia-hap-report", "version": 1}


def map_report(path) -> dict:
    """The JSON-ready summary of the map file at ``path``.

    Keys: ``schema``, ``scenario``, ``poses``, ``reachable`` (poses with a
    collision-free IK branch), ``subspace_sizes`` (descending),
    ``r_star_size``, ``classes`` (counts of ``unreachable``, ``collision``,
    ``configuration_change``), ``reproducible``, ``build_time_s``,
    ``eps_rad``, ``parameters``, ``dynamic_objects`` (names).
    """
    meta, a = read_meta(path)
    status = a.get("status")
    if status is None:
        from lfdia_drake.common.errors import SchemaError

        raise SchemaError(f"{path}: HAP map lacks 'status'")
    counts = {STATUS_NAMES[k]: int(np.count_nonzero(status == k)) for k in STATUS_NAMES}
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
    }


def format_report(r: dict) -> str:
    """Human-readable lines of :func:`map_report`'s dict."""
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
    ]
    if r["dynamic_objects"]:
        lines.append(f"  dynamic objects             {', '.join(r['dynamic_objects'])}")
    return "\n".join(lines)
