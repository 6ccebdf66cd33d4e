"""JSON Schema of a learned-task file (schema ``task``, version 1).

Every value a loader reads is described here, so a bad value anywhere in
the file is refused with its path (``skills[2].n_basis = -3: ...``) before
anything is built from it. The skill-level copies of CDMP settings
(``n_basis``, ``stiffness``, ``alpha_s``, ``tau_demonstration_s``) must
also agree with the skill's ``cdmp`` (:func:`check_skill_consistency`):
editing one and not the other is refused instead of ignored.
"""

from __future__ import annotations

import math

from lfdia_drake.cdmp.json_io import JSON_SCHEMA as CDMP_SCHEMA, POSITION
from lfdia_drake.common.errors import SchemaError
from lfdia_drake.common.json_schema import number, vector
from lfdia_drake.common.skill_names import GENERIC, ROLES, SKILLS
from lfdia_drake.common.values import MAX_DURATION_S, MAX_STIFFNESS

POSE = {"type": "object", "required": ["p_m", "q_wxyz"],
        "properties": {"p_m": POSITION, "q_wxyz": vector(4, minimum=-1.01, maximum=1.01)}}

SKILL = {
    "type": "object",
    "required": ["name", "role", "t_start_s", "t_end_s", "tau_demonstration_s", "n_basis", "stiffness", "alpha_s",
                 "goal_frame", "X_FGoal", "X_WStart", "X_WGoal", "cdmp"],
    "properties": {
        "name": {"enum": [*SKILLS, GENERIC]},
        "role": {"enum": list(ROLES)},
        "t_start_s": number(), "t_end_s": number(),
        "tau_demonstration_s": number(exclusive_minimum=0, maximum=MAX_DURATION_S, limit="MAX_DURATION_S"),
        "n_basis": {"type": "integer", "minimum": 1},
        "stiffness": number(exclusive_minimum=0, maximum=MAX_STIFFNESS, limit="MAX_STIFFNESS"),
        "alpha_s": number(exclusive_minimum=0),
        "sigma_per_s": {"anyOf": [number(exclusive_minimum=0), {"type": "null"}]},
        "goal_frame": {"enum": ["workpiece", "assembly_point", "world"]},
        "X_FGoal": POSE, "X_WStart": POSE, "X_WGoal": POSE,
        "gripper": {"type": "array", "items": {
            "type": "object", "required": ["action", "phase"],
            "properties": {"action": {"enum": ["close", "open"]}, "phase": number(exclusive_minimum=0, maximum=1),
                           "t_s": {"anyOf": [number(), {"type": "null"}, {"const": "NaN"}]}}}},
        "demonstrated": {"type": "object"},
        "mtm": {"type": "object"},
        "cdmp": CDMP_SCHEMA,
    },
}

TASK = {
    "type": "object",
    "required": ["schema", "accuracy", "parameters", "objects", "start", "end", "skills"],
    "properties": {
        "schema": {"type": "object", "required": ["name", "version"],
                   "properties": {"name": {"const": "task"}, "version": {"const": 1}}},
        "source": {"type": "string"},
        "accuracy": {"enum": ["low", "moderate", "high"]},
        "parameters": {"type": "string"},
        "segmentation": {"type": "object"},
        "gripper_initial": number(minimum=0, maximum=1),
        "fit_seconds": number(minimum=0),
        "objects": {"type": "object", "additionalProperties": POSE},
        "start": POSE, "end": POSE,
        "skills": {"type": "array", "minItems": 1, "items": SKILL},
    },
}


def check_skill_consistency(d: dict, where: str) -> None:
    """SchemaError if a skill's own copies of its CDMP settings differ from its ``cdmp``."""
    c = d["cdmp"]
    pairs = (("n_basis", d["n_basis"], c["n_basis"]), ("alpha_s", d["alpha_s"], c["alpha_s"]),
             ("tau_demonstration_s", d["tau_demonstration_s"], c["tau_s"]),
             ("stiffness", d["stiffness"], c["stiffness"][0]))
    for key, mine, theirs in pairs:
        if not math.isclose(float(mine), float(theirs), rel_tol=1e-9, abs_tol=1e-12):
            raise SchemaError(f"{where}.{key} = {mine!r} disagrees with its cdmp ({theirs!r}); "
                              f"edit both or neither")
