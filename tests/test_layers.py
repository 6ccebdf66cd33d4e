"""The architecture rule of pyproject.toml, checked with import-linter.

systems/, diagrams/ and models/ live beside lfdia_drake/ (design card) and
are linked into it (lfdia_drake/systems -> ../systems, ...), so import-linter,
which walks the package's folder, sees the whole installed tree when run
from the project root, as here.
"""

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import grimp
import pytest

ROOT = Path(__file__).resolve().parents[1]
def assemble(tmp: Path) -> Path:
    """A copy of the source tree (links followed) to inject wrong-way imports into."""
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.csv", "*.urdf", "*.sdf", "*.yaml", "*.md")
    shutil.copytree(ROOT / "lfdia_drake", tmp / "lfdia_drake", ignore=ignore)
    return tmp


def lint(tmp: Path) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("lint-imports")
    return subprocess.run([str(exe), str(ROOT / "pyproject.toml"), "--no-cache"],
                          cwd=tmp, env={"PYTHONPATH": str(tmp), "PATH": "/usr/bin:/bin"},
                          capture_output=True, text=True, timeout=120)


def test_layer_contracts_hold():
    for name in ("systems", "diagrams", "models"):
        assert (ROOT / "lfdia_drake" / name).resolve() == (ROOT / name).resolve()
    res = lint(ROOT)
    assert res.returncode == 0, res.stdout + res.stderr


@pytest.mark.parametrize("module, wrong_import", [
    ("common/rotations.py", "import lfdia_drake.mtm.task"),          # lower layer imports an upper one
    ("fields/superquadric.py", "import lfdia_drake.mtm.skills"),     # independent siblings
])
def test_a_wrong_way_import_fails_the_contract(tmp_path, module, wrong_import):
    tree = assemble(tmp_path)
    path = tree / "lfdia_drake" / module
    path.write_text(path.read_text() + f"\n{wrong_import}  # injected by the test\n")
    res = lint(tree)
    assert res.returncode != 0
    assert "BROKEN" in res.stdout


def test_no_import_cycles(tmp_path):
    """No module imports one that (transitively) imports it, counting imports
    inside functions too (they only hide a cycle)."""
    tree = assemble(tmp_path)
    sys.path.insert(0, str(tree))
    try:
        graph = grimp.build_graph("lfdia_drake", cache_dir=None)
    finally:
        sys.path.remove(str(tree))
    cycles = []
    for module in sorted(graph.modules):
        for imported in graph.find_modules_directly_imported_by(module):
            if graph.find_shortest_chain(importer=imported, imported=module):
                cycles.append((module, imported))
    # a package's __init__ re-exporting its own modules is not a cycle of ideas
    cycles = [(a, b) for a, b in cycles if not (b.startswith(a + ".") or a.startswith(b + "."))]
    assert not cycles, cycles


CORE = ("common", "demonstration", "cdmp", "mtm", "fields", "robot", "hap", "guidance", "hardware", "data")
SYSTEM_MODULES = ("pydrake.systems", "pydrake.all")


def drake_system_imports(folder: Path) -> list:
    """``(file, line, module)`` of every import of pydrake.systems or pydrake.all below ``folder``."""
    found = []
    for path in sorted(folder.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
                [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            found += [(path.name, node.lineno, n) for n in names
                      if any(n == m or n.startswith(m + ".") for m in SYSTEM_MODULES)]
    return found


def test_the_numerical_core_builds_no_drake_systems():
    for sub in CORE:
        assert drake_system_imports(ROOT / "lfdia_drake" / sub) == [], sub


def test_the_drake_system_rule_sees_an_injected_import(tmp_path):
    (tmp_path / "m.py").write_text("import numpy\nfrom pydrake.systems.framework import LeafSystem\n")
    assert drake_system_imports(tmp_path) == [("m.py", 2, "pydrake.systems.framework")]
