"""Save and load fitted CDMPs as JSON (schema ``cdmp``, version 1).

The file holds everything a rollout needs: basis size and ``alpha_s``
(centres and widths follow from them, eq. 3.4), weights (N, 6), gains,
the demonstrated duration and start/goal poses, and the fit settings.
"""

from __future__ import annotations

import numpy as np

from lfdia_drake.cdmp.model import CartesianDmp
from lfdia_drake.cdmp.basis import RbfBasis
from lfdia_drake.common.errors import SchemaError
from lfdia_drake.common.atomic_io import check_schema, schema, write_json
from lfdia_drake.common.json_schema import load_json_text, number, validate, vector
from lfdia_drake.common.values import MAX_DAMPING, MAX_DURATION_S, MAX_POSITION_M, MAX_STIFFNESS

SCHEMA_NAME = "cdmp"

#: A position, m, within the workcell's named bound (MAX_POSITION_M).
POSITION = vector(3, minimum=-MAX_POSITION_M, maximum=MAX_POSITION_M, limit="MAX_POSITION_M")

#: JSON Schema of a CDMP file (and of a task skill's ``cdmp`` object).
JSON_SCHEMA = {
    "type": "object",
    "required": ["schema", "n_basis", "alpha_s", "tau_s", "stiffness", "damping", "p_start_m", "q_start_wxyz",
                 "p_goal_m", "q_goal_wxyz", "weights"],
    "properties": {
        "schema": {"type": "object", "required": ["name", "version"],
                   "properties": {"name": {"const": SCHEMA_NAME}, "version": {"const": 1}}},
        "n_basis": {"type": "integer", "minimum": 1},
        "alpha_s": number(exclusive_minimum=0),
        "tau_s": number(exclusive_minimum=0, maximum=MAX_DURATION_S, limit="MAX_DURATION_S"),
        "stiffness": vector(6, exclusive_minimum=0, maximum=MAX_STIFFNESS, limit="MAX_STIFFNESS"),
        "damping": vector(6, exclusive_minimum=0, maximum=MAX_DAMPING, limit="MAX_DAMPING"),
        "p_start_m": POSITION, "p_goal_m": POSITION,
        "q_start_wxyz": vector(4, minimum=-1.01, maximum=1.01),
        "q_goal_wxyz": vector(4, minimum=-1.01, maximum=1.01),
        "weights": {"type": "array", "minItems": 1, "items": vector(6)},
        "info": {"type": "object"},
    },
}


def cdmp_to_dict(dmp: CartesianDmp) -> dict:
    """JSON-ready dict of ``dmp`` including its ``schema`` field."""
    return {
        "schema": schema(SCHEMA_NAME, 1),
        "n_basis": dmp.n_basis,
        "alpha_s": dmp.alpha_s,
        "tau_s": dmp.tau,
        "stiffness": dmp.stiffness,
        "damping": dmp.damping,
        "p_start_m": dmp.p_start,
        "q_start_wxyz": dmp.q_start,
        "p_goal_m": dmp.p_goal,
        "q_goal_wxyz": dmp.q_goal,
        "weights": dmp.weights,
        "info": dmp.info,
    }


def cdmp_from_dict(data: dict, *, where: str = "cdmp") -> CartesianDmp:
    """Inverse of :func:`cdmp_to_dict`; SchemaError on missing or bad fields."""
    check_schema(data, schema=SCHEMA_NAME, versions=(1,), where=where)
    validate(data, JSON_SCHEMA, where=where)
    if len(data["weights"]) != data["n_basis"]:
        raise SchemaError(f"{where}: weights has {len(data['weights'])} rows but n_basis = {data['n_basis']}")
    try:
        basis = RbfBasis(int(data["n_basis"]), alpha_s=float(data["alpha_s"]))
        return CartesianDmp(
            basis=basis,
            weights=np.asarray(data["weights"], dtype=float),
            stiffness=np.asarray(data["stiffness"], dtype=float),
            damping=np.asarray(data["damping"], dtype=float),
            tau=float(data["tau_s"]),
            p_start=np.asarray(data["p_start_m"], dtype=float),
            q_start=np.asarray(data["q_start_wxyz"], dtype=float),
            p_goal=np.asarray(data["p_goal_m"], dtype=float),
            q_goal=np.asarray(data["q_goal_wxyz"], dtype=float),
            info=data.get("info", {}),
        )
    except KeyError as exc:
        raise SchemaError(f"{where}: missing field {exc.args[0]!r}") from None
    except (TypeError, ValueError) as exc:
        raise SchemaError(f"{where}: {exc}") from None


def save_cdmp(path, dmp: CartesianDmp):
    """Write ``dmp`` to ``path`` as JSON (atomically)."""
    return write_json(path, cdmp_to_dict(dmp))


def load_cdmp(path) -> CartesianDmp:
    """Read a CDMP written by :func:`save_cdmp`, validated as a whole (SchemaError names the bad value)."""
    data = load_json_text(path)
    check_schema(data, schema=SCHEMA_NAME, versions=(1,), where=str(path))
    return cdmp_from_dict(data, where=str(path))
