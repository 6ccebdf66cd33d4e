"""The project's JSON validation keeps jsonschema's optional rfc3987 format checker out (2.4 s of CPU at import)."""

import importlib.util
import subprocess
import sys

import pytest

from lfdia_drake.common.errors import SchemaError
from lfdia_drake.common.json_schema import validate, vector

pytest.importorskip("jsonschema")

PROBE = """
import sys
from lfdia_drake.common.json_schema import validate, vector
validate([1.0, 2.0, 3.0], vector(3), where="probe")
print("rfc3987_syntax" in sys.modules and sys.modules["rfc3987_syntax"] is not None)
"""


@pytest.mark.skipif(importlib.util.find_spec("rfc3987_syntax") is None, reason="rfc3987_syntax not installed")
def test_validation_does_not_import_the_rfc3987_grammars():
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "False"


def test_validation_still_refuses_a_bad_value_with_its_path():
    with pytest.raises(SchemaError, match=r"where.*\[1\]"):
        validate([1.0, "x", 3.0], vector(3), where="where")
