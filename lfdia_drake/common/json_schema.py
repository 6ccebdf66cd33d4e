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
import math
from pathlib import Path

from lfdia_drake.common.errors import SchemaError

class _Literal(str):
    """A ``NaN``/``Infinity``/``-Infinity`` literal of the JSON text (Python's json module accepts them)."""


_NON_FINITE = {name: _Literal(name) for name in ("NaN", "Infinity", "-Infinity")}


def number(minimum=None, exclusive_minimum=None, maximum=None, limit: str = "") -> dict:
    """Schema of a finite JSON number with optional bounds; ``limit`` names the constant behind them
    (shown in the error)."""
    s = {"type": "number"}
    if limit:
        s["$comment"] = limit
    for key, v in (("minimum", minimum), ("exclusiveMinimum", exclusive_minimum), ("maximum", maximum)):
        if v is not None:
            s[key] = v
    return s


def vector(n: int, **bounds) -> dict:
    """Schema of an array of ``n`` finite numbers."""
    return {"type": "array", "items": number(**bounds), "minItems": n, "maxItems": n}


def load_json_text(path, *, allow_non_finite: bool = True) -> object:
    """Parse a JSON file; SchemaError on unreadable files and on numbers no float holds.

    ``NaN``/``Infinity`` literals become marker strings (the schema refuses
    them where a number belongs, or accepts them where it says so) unless
    ``allow_non_finite`` is False, when they are refused here too. A number
    that overflows a float (``1e400``) is always refused here, with its path:
    it would otherwise pass the schema as ``inf``. Only regular files up to
    :data:`~lfdia_drake.common.inputs.MAX_INPUT_BYTES` are read.
    """
    from lfdia_drake.common.inputs import read_input_text

    path = Path(path)
    try:
        text = read_input_text(path, what="JSON file", error=SchemaError)
    except FileNotFoundError:
        raise SchemaError(f"{path}: file not found") from None
    except IsADirectoryError:
        raise SchemaError(f"{path}: is a directory, not a JSON file") from None
    except UnicodeDecodeError:
        raise SchemaError(f"{path}: not a text (UTF-8) file") from None
    return parse_json_text(text, where=str(path), allow_non_finite=allow_non_finite)


class _Overflow(str):
    """The text of a JSON number that overflows a float (``1e400``)."""


def _parse_float(text: str):
    v = float(text)
    return v if math.isfinite(v) else _Overflow(text)


def parse_json_text(text: str, *, where: str, allow_non_finite: bool = True) -> object:
    """:func:`load_json_text` of a string; ``where`` names it in errors."""
    try:
        data = json.loads(text, parse_constant=lambda name: _NON_FINITE[name], parse_float=_parse_float)
    except json.JSONDecodeError as exc:
        raise SchemaError(f"{where}: not valid JSON ({exc})") from None
    except RecursionError:
        raise SchemaError(f"{where}: not valid JSON (nested too deeply for this reader)") from None
    bad = _first_non_finite(data, also_literals=not allow_non_finite)
    if bad is not None:
        at, value = bad
        raise SchemaError(f"{where}: {_path_text(at)} = {value}: must be a finite number")
    return data


def _first_non_finite(data, *, also_literals: bool):
    """(path, text) of the first non-finite number in ``data`` (iterative: any depth), or None."""
    stack = [((), data)]
    while stack:
        at, v = stack.pop()
        if isinstance(v, _Overflow) or (also_literals and isinstance(v, _Literal)):
            return at, v
        if isinstance(v, dict):
            stack.extend((at + (k,), x) for k, x in reversed(list(v.items())))
        elif isinstance(v, list):
            stack.extend((at + (i,), x) for i, x in reversed(list(enumerate(v))))
    return None


def _path_text(parts) -> str:
    out = ""
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out or "(top level)"


def _import_jsonschema():
    """jsonschema, without the optional ``rfc3987_syntax`` format checker.

    jsonschema imports ``rfc3987_syntax`` when it is installed (the Jupyter
    extra brings it), which builds its grammars at import: about 2.4 s of CPU,
    more than a HAP map build. The project's schemas use no ``format``, so the
    checker is kept out unless something else has already imported it.
    """
    import sys

    sys.modules.setdefault("rfc3987_syntax", None)  # None: "import rfc3987_syntax" raises ImportError
    import jsonschema

    return jsonschema


def validate(data, json_schema: dict, *, where: str) -> None:
    """SchemaError naming ``where`` and the path of the first bad value unless ``data`` fits."""
    jsonschema = _import_jsonschema()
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
    named = f" ({err.schema['$comment']})" if isinstance(err.schema, dict) and "$comment" in err.schema else ""
    raise SchemaError(f"{where}: {_path_text(err.absolute_path)} = {shown}: {err.message}{named}")
