"""Package discovery for the design card's layout.

``lfdia_drake/`` is the core; ``systems/``, ``diagrams/`` and ``models/``
sit beside it at the top level but install as ``lfdia_drake.systems``,
``lfdia_drake.diagrams`` and ``lfdia_drake.models``. setuptools' own
``find`` cannot rename a folder's packages, so they are found here, root
by root. Everything else is in pyproject.toml.
"""

from setuptools import find_packages, setup

MAPPED = {"lfdia_drake": "lfdia_drake", "lfdia_drake.systems": "systems",
          "lfdia_drake.diagrams": "diagrams", "lfdia_drake.models": "models"}

packages, package_dir = [], {}
for name, folder in MAPPED.items():
    packages.append(name)
    package_dir[name] = folder
    packages += [f"{name}.{sub}" for sub in find_packages(folder) if f"{name}.{sub}" not in MAPPED]

setup(packages=packages, package_dir=package_dir)
