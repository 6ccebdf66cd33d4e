"""Check a composed YAML node against a dataclass schema, before Drake parses it.

``yaml_load_typed`` reports a wrong field without its line; walking the
node tree first gives errors as ``source:line:column: field.path: problem``
(used by :mod:`lfdia_drake.robot.scenario`).
"""

# No "from __future__ import annotations": the schemas' field types are read at run time.

import dataclasses
import typing

import numpy as np
import yaml

from lfdia_drake.common.errors import ScenarioError

def check_yaml_against_schema(node, schema, *, source: str, path: str = "") -> None:
    """Walk a composed YAML node against a dataclass schema.

    Checks mapping keys against the fields of dataclasses and of pydrake's
    serialisable types (``__fields__``), sequences against ``List[...]``
    and scalars against float/int/bool; raises ScenarioError with
    ``source:line:column: field.path: problem``. Types it cannot check
    (variants such as Drake's rotations) are left to ``yaml_load_typed``.
    """

    def where(n, p):
        m = n.start_mark
        return f"{source}:{m.line + 1}:{m.column + 1}: {p or '<top>'}"

    def walk(n, t, p):
        origin = typing.get_origin(t)
        args = typing.get_args(t)
        if origin is typing.Union:
            rest = [a for a in args if a is not type(None)]
            if isinstance(n, yaml.ScalarNode) and n.tag.endswith(":null"):
                if len(rest) < len(args):
                    return
            if len(rest) == 1:
                walk(n, rest[0], p)
            elif n.tag.startswith("!"):  # a tagged variant such as !Rpy
                for a in rest:
                    if getattr(a, "__name__", "") == n.tag[1:]:
                        walk(n, a, p)
            return
        if origin in (list, typing.List):
            if not isinstance(n, yaml.SequenceNode):
                raise ScenarioError(f"{where(n, p)}: expected a list, got {_describe(n)}")
            for i, item in enumerate(n.value):
                walk(item, args[0] if args else typing.Any, f"{p}[{i}]")
            return
        fields = _schema_fields(t)
        if fields is not None:
            if not isinstance(n, yaml.MappingNode):
                raise ScenarioError(f"{where(n, p)}: expected a mapping with fields {', '.join(fields)}, got {_describe(n)}")
            for k, v in n.value:
                key = k.value
                if key not in fields:
                    raise ScenarioError(
                        f"{where(k, (p + '.' if p else '') + str(key))}: unknown field (known: {', '.join(fields)})"
                    )
                walk(v, fields[key], (p + "." if p else "") + key)
            return
        if t is np.ndarray:
            if isinstance(n, yaml.SequenceNode):
                for i, item in enumerate(n.value):
                    walk(item, np.ndarray if isinstance(item, yaml.SequenceNode) else float, f"{p}[{i}]")
                return
            t = float
        if t in (float, int, bool, str):
            if not isinstance(n, yaml.ScalarNode):
                raise ScenarioError(f"{where(n, p)}: expected a {t.__name__}, got {_describe(n)}")
            if t in (float, int):
                try:
                    float(n.value)
                except ValueError:
                    raise ScenarioError(f"{where(n, p)}: expected a number, got '{n.value}'") from None
            if t is bool and n.value.lower() not in ("true", "false", "yes", "no", "on", "off"):
                raise ScenarioError(f"{where(n, p)}: expected true or false, got '{n.value}'")

    walk(node, schema, path)


def _schema_fields(t):
    if dataclasses.is_dataclass(t):
        hints = typing.get_type_hints(t)
        return {f.name: hints[f.name] for f in dataclasses.fields(t)}
    fields = getattr(t, "__fields__", None)
    if isinstance(fields, tuple) and all(hasattr(f, "name") for f in fields):
        return {f.name: f.type for f in fields}
    return None


def _describe(n) -> str:
    if isinstance(n, yaml.ScalarNode):
        return f"'{n.value}'"
    return "a list" if isinstance(n, yaml.SequenceNode) else "a mapping"
