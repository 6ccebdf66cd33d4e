"""Atomic file writing and schema-versioned JSON, shared by every saver.

Nothing is written half-way: content goes to a temporary file in the target
directory and is renamed over the target only when complete.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

from lfdia_drake.common.errors import SchemaError


def atomic_write_text(path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (temp file + rename), UTF-8."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temp file + fsync + rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual mode
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _default(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def write_json(path, data: dict) -> Path:
    """Write a dict (which must hold a ``schema`` key) as JSON atomically."""
    if "schema" not in data:
        raise SchemaError(f"refusing to write {path}: no 'schema' field")
    return atomic_write_text(path, json.dumps(data, indent=2, default=_default, allow_nan=False) + "\n")


def read_json(path, *, schema: str, versions=(1,)) -> dict:
    """Read JSON written by :func:`write_json` and check its schema.

    ``schema`` is the expected schema name; the file's ``schema`` field must
    be ``{"name": schema, "version": v}`` with ``v`` in ``versions``.
    """
    from lfdia_drake.common.json_schema import load_json_text

    path = Path(path)
    data = load_json_text(path, allow_non_finite=False)
    check_schema(data, schema=schema, versions=versions, where=str(path))
    return data


def check_schema(data, *, schema: str, versions=(1,), where: str = "data") -> None:
    """Raise SchemaError unless ``data['schema']`` names ``schema`` at a known version."""
    if not isinstance(data, dict) or "schema" not in data:
        raise SchemaError(f"{where}: missing 'schema' field")
    s = data["schema"]
    if not isinstance(s, dict) or s.get("name") != schema:
        raise SchemaError(f"{where}: schema is {s!r}, expected name '{schema}'")
    if s.get("version") not in versions:
        raise SchemaError(
            f"{where}: schema '{schema}' version {s.get('version')!r} is not supported (known: {list(versions)})"
        )


def schema(name: str, version: int = 1) -> dict:
    """The ``schema`` field value for a file of this kind."""
    return {"name": name, "version": version}
