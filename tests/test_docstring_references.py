"""Every dotted reference to the package in docstrings, comments and docs names
something that exists (issue 21: references to removed modules misled readers).

A reference is ``lfdia_drake.a.b.C`` anywhere in the sources, the tests,
benchmarks, notebooks, docs and README, or a relative Sphinx role such as
``:mod:`.rotations``` inside a package's module. It resolves when its longest
module prefix is importable and the rest are attributes of that module.
"""

from __future__ import annotations

import importlib
import importlib.util
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ABSOLUTE = re.compile(r"lfdia_drake(?:\.[A-Za-z_][A-Za-z_0-9]*)+")
RELATIVE = re.compile(r":(?:mod|class|func|meth|data|attr):`~?(\.[A-Za-z_][A-Za-z_0-9.]*)`")
# The installed names of the top-level folders (setup.py maps them).
INSTALLED_AS = {"systems": "lfdia_drake.systems", "diagrams": "lfdia_drake.diagrams"}


def _files():
    for folder in ("lfdia_drake", "systems", "diagrams", "tests", "benchmarks", "docs", "notebooks"):
        for path in (ROOT / folder).rglob("*"):
            rel = path.relative_to(ROOT).as_posix()
            # lfdia_drake/{systems,diagrams,models} are links to the top-level folders
            if rel.startswith(("lfdia_drake/systems/", "lfdia_drake/diagrams/", "lfdia_drake/models/")):
                continue
            if path.suffix in (".py", ".md", ".ipynb") and path.is_file() and path != Path(__file__).resolve():
                yield path
    yield ROOT / "README.md"


def _package_of(path: Path) -> str | None:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[0] in INSTALLED_AS:
        parts = INSTALLED_AS[parts[0]].split(".") + parts[1:]
    elif parts[0] != "lfdia_drake":
        return None
    return ".".join(parts[:-1] if parts[-1] != "__init__" else parts[:-1])


def _resolves(name: str) -> bool:
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        try:
            spec = importlib.util.find_spec(".".join(parts[:i]))
        except (ModuleNotFoundError, ValueError):
            spec = None
        if spec is not None:
            break
    else:
        return False
    obj = importlib.import_module(".".join(parts[:i]))
    for attr in parts[i:]:
        if not hasattr(obj, attr):
            return False
        obj = getattr(obj, attr)
    return True


def _references():
    for path in _files():
        package = _package_of(path)
        for lineno, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            for m in ABSOLUTE.finditer(line):
                yield path, lineno, m.group(0)
            if package:
                for m in RELATIVE.finditer(line):
                    yield path, lineno, package + m.group(1)


def test_every_package_reference_resolves():
    seen, broken = {}, []
    for path, lineno, name in _references():
        if name not in seen:
            seen[name] = _resolves(name)
        if not seen[name]:
            broken.append(f"{path.relative_to(ROOT)}:{lineno}: {name}")
    assert len(seen) > 100, "the scan found too few references to be looking at the sources"
    assert not broken, "references to names that do not exist:\n" + "\n".join(broken)


def test_the_check_catches_a_removed_module():
    assert _resolves("lfdia_drake.robot.collision.CollisionModel")
    assert not _resolves("lfdia_drake.collision.CollisionModel")
    assert not _resolves("lfdia_drake.robot.collision.NoSuchThing")
