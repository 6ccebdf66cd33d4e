"""Whole-file validation of the project's JSON files against JSON Schemas.

A loader reads the text with :func:`load_json_text`, which keeps ``NaN``
and ``Infinity`` (that Python's json module accepts) as marker strings so
the schema rejects them where a number belongs, and then calls
:func:`validate` which raises :class:`~lfdia_drake.common.errors.SchemaError`
naming the file and the path of the first bad value
(``skills[2].cdmp.weights[3][1]``).
"""

from __future__ import annotations

import json
from pathlib import Path

from lfdia_drake.common.errors import SchemaError

_NON_FINITE = {"NaN": "NaN", "Infinity": "Infinity", "-Infinity": "-Infinity"}


def number(minimum=None, exclusive_minimum=None, maximum=None) -> dict:
    """Schema of a finite JSON number with optional bounds."""
    s = {"type": "number"}
    for key, v in (("minimum", minimum), ("exclusiveMinimum", exclusive_minimum), ("maximum", maximum)):
        if v is not None:
            s[key] = v
    return s


def vector(n: int, **bounds) -> dict:
    """Schema of an array of ``n`` finite numbers."""
    return {"type": "array", "items": number(**bounds), "minItems": n, "maxItems": n}


def load_json_text(path) -> object:
    """Parse a JSON file; non-finite numbers become marker strings. SchemaError on unreadable files."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SchemaError(f"{path}: file not found") from None
    except IsADirectoryError:
        raise SchemaError(f"{path}: is a directory, not a JSON file") from None
    except UnicodeDecodeError:
        raise SchemaError(f"{path}: not a text (UTF-8) file") from None
    try:
        return json.loads(text, parse_constant=lambda name: _NON_FINITE[name])
    except json.JSONDecodeError as exc:
        raise SchemaError(f"{path}: not valid JSON ({exc})") from None


def _path_text(parts) -> str:
    out = ""
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out or "(top level)"


def validate(data, json_schema: dict, *, where: str) -> None:
    """SchemaError naming ``where`` and the path of the first bad value unless ``data`` fits."""
    import jsonschema

    validator = jsonschema.Draft202012Validator(json_schema)
    errors = sorted(validator.iter_errors(data), key=lambda e: (list(e.absolute_path).__len__(), str(e.absolute_path)))
    if not errors:
        return
    err = jsonschema.exceptions.best_match(errors)
    value = err.instance
    short = isinstance(value, list) and len(value) <= 8 and not any(isinstance(v, (dict, list)) for v in value)
    shown = repr(value) if not isinstance(value, (dict, list)) or short else type(value).__name__
    if err.validator == "required":
        missing = [k for k in err.validator_value if isinstance(value, dict) and k not in value]
        at = f" in {_path_text(err.absolute_path)}" if err.absolute_path else ""
        raise SchemaError(f"{where}: missing field {missing[0]!r}{at}" if missing else f"{where}: {err.message}")
    if isinstance(value, str) and value in _NON_FINITE:
        raise SchemaError(f"{where}: {_path_text(err.absolute_path)} = {value}: must be a finite number")
    raise SchemaError(f"{where}: {_path_text(err.absolute_path)} = {shown}: {err.message}")
