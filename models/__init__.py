"""Robot, gripper and workcell models of lfdia-drake, as a ROS-style package.

``package.xml`` names the package ``lfdia_drake_models``; model files refer
to each other with ``package://lfdia_drake_models/...`` URLs. Register it on
a Drake parser with :func:`add_package`.
"""

from __future__ import annotations

from pathlib import Path

PACKAGE_NAME = "lfdia_drake_models"
MODELS_DIR = Path(__file__).resolve().parent


def package_xml() -> Path:
    """Path of this package's ``package.xml``."""
    return MODELS_DIR / "package.xml"


def add_package(parser) -> None:
    """Register the models package on a ``pydrake.multibody.parsing.Parser``."""
    pm = parser.package_map()
    if not pm.Contains(PACKAGE_NAME):
        pm.AddPackageXml(str(package_xml()))
