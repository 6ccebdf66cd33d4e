"""Example data shipped with lfdia-drake.

``demonstrations/`` holds synthetic pick-and-place demonstrations in the
project's CSV format; its README states the command that regenerates each.
``gains/`` holds field gains YAML files (docs/formats.md, "Field gains
YAML"): ``pick_place_example.yaml``, the gains of ``lfdia example``;
``lfdia_validation.yaml``, Table B.5's (``lfdia experiment ch6-validation``).
"""

from __future__ import annotations

from pathlib import Path

from lfdia_drake.common.errors import InputError

DEMONSTRATIONS = Path(__file__).resolve().parent / "demonstrations"
GAINS = Path(__file__).resolve().parent / "gains"


def gains_path(name: str) -> Path:
    """Path of a shipped field gains YAML file, e.g. ``"lfdia_validation.yaml"``."""
    path = GAINS / name
    if Path(name).name != name or not path.is_file():
        raise InputError(f"no shipped gains file '{name}' (available: "
                         f"{', '.join(sorted(p.name for p in GAINS.glob('*.yaml')))})")
    return path


def list_examples() -> list:
    """Names (with ``.csv``) of the shipped example demonstrations, sorted."""
    return sorted(p.name for p in DEMONSTRATIONS.glob("*.csv"))


def example_path(name: str) -> Path:
    """Path of a shipped example demonstration.

    Parameters
    ----------
    name : str
        File name, with or without ``.csv``, e.g. ``"pick_and_place"``.

    Raises
    ------
    InputError
        If no such example is shipped (the message lists the available ones).
    """
    file = name if str(name).endswith(".csv") else f"{name}.csv"
    path = DEMONSTRATIONS / file
    if Path(file).name != file or not path.is_file():
        available = ", ".join(list_examples()) or "none"
        raise InputError(f"no example demonstration '{name}' (available: {available})")
    return path
