"""The one vocabulary of MTM-1 skill names (thesis Section 4.1, Table 4.4).

Scenario files (a superquadric's ``skills`` list), the parameter tables,
task JSON and the code all use these names; anything else is refused on
load. ``reach_final`` is the reach after the release (Table B.5 gives it
its own parameters); ``generic`` is the single skill of an unsegmented
demonstration.
"""

from __future__ import annotations

from lfdia_drake.common.errors import InputError

#: The MTM-1 elements of pick-and-place, in the order they occur.
SKILLS = ("reach", "grasp", "move", "position", "release")
#: One skill for a whole demonstration that was not segmented.
GENERIC = "generic"
#: Parameter roles: the skills, the final reach, and the generic skill.
ROLES = (*SKILLS, "reach_final", GENERIC)


def check_role(name, *, field: str) -> str:
    """``name`` if it is one of :data:`ROLES`; InputError naming ``field`` otherwise."""
    if name not in ROLES:
        raise InputError(f"{field} = {name!r}: unknown skill; expected one of {', '.join(ROLES)}")
    return name
