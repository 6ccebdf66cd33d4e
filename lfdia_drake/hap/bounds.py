"""What a HAP map bounds, measured on its stored configurations (thesis Section 3.3).

The eps-GHA promises that neighbouring poses map to configurations within
eps. :func:`neighbour_jumps` measures the largest joint jump (L-inf over
the six joints, rad, of the stored joint values: the motion the arm makes,
no 2 pi wrapping) between R* poses that are graph neighbours (positions
within the ball radius), per orientation and over all of them, and, apart,
between neighbours of different orientations, which no variant of the map
bounds (45 degree tilts between the orientations of ``chapter3_wall`` need
wrist motions of more than eps for about 60 % of those pairs).
"""

from __future__ import annotations

import numpy as np

from lfdia_drake.hap.graph import neighbour_pairs


def _jumps(configurations, pairs) -> np.ndarray:
    if len(pairs) == 0:
        return np.zeros(0)
    return np.max(np.abs(configurations[pairs[:, 0]] - configurations[pairs[:, 1]]), axis=1)


def neighbour_jumps(positions, orientation, configurations, members, *, radius: float, eps: float,
                    quaternions=None) -> dict:
    """Largest joint jumps between neighbouring member poses.

    Parameters
    ----------
    positions : (N, 3) m; orientation : (N,) int labels (equal: same orientation);
    configurations : (N, 6) rad (rows of non-members ignored); members : (N,) bool (R*);
    radius : ball radius (m); eps : rad (pairs above it are counted);
    quaternions : (N, 4), optional, to name each orientation in the result.

    Returns
    -------
    dict with ``max_neighbour_jump_rad`` (same-orientation pairs, all
    orientations; None without pairs), ``neighbour_pairs``, ``pairs_over_eps``,
    ``per_orientation`` (list: ``orientation`` label, ``orientation_wxyz``,
    ``r_star_poses``, ``neighbour_pairs``, ``max_neighbour_jump_rad``,
    ``pairs_over_eps``) and ``cross_orientation`` (``neighbour_pairs``,
    ``max_neighbour_jump_rad``, ``pairs_over_eps``: not bounded by the map).
    """
    idx = np.flatnonzero(members)
    orientation = np.asarray(orientation)
    pairs = idx[neighbour_pairs(np.asarray(positions)[idx], radius)] if len(idx) else np.zeros((0, 2), int)
    same = orientation[pairs[:, 0]] == orientation[pairs[:, 1]]
    jump = _jumps(np.asarray(configurations), pairs)

    def summary(sel):
        j = jump[sel]
        return {"neighbour_pairs": int(len(j)), "max_neighbour_jump_rad": float(j.max()) if len(j) else None,
                "pairs_over_eps": int(np.count_nonzero(j > eps))}

    per = []
    for label in np.unique(orientation):
        row = {"orientation": int(label)}
        if quaternions is not None:
            row["orientation_wxyz"] = [float(x) for x in quaternions[np.argmax(orientation == label)]]
        row["r_star_poses"] = int(np.count_nonzero(members & (orientation == label)))
        row.update(summary(same & (orientation[pairs[:, 0]] == label)))
        per.append(row)
    out = summary(same)
    out["per_orientation"] = per
    out["cross_orientation"] = summary(~same)
    return out
