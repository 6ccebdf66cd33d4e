"""Cartesian dynamic movement primitives (thesis Sections 3.1, 4.3, 5.4;
eqs. 3.2 to 3.7, 5.26, 5.27): RBF basis and canonical phase (:mod:`.basis`),
numerical differentiation (:mod:`.differentiation`), the model and its fit
(:mod:`.model`), state and rollout records (:mod:`.state`), Euler and RK4
rollouts with coupling (:mod:`.rollout`), JSON I/O (:mod:`.json_io`) and
single-CDMP learning from a file (:mod:`.single`).

Poses at this layer: positions (3,) m and quaternions (4,) (w, x, y, z) as
separate arrays.
"""

import importlib

# Imported on first use (PEP 562): `lfdia --help` reaches the fit defaults of
# :mod:`.settings` without importing NumPy and SciPy (issue 24).
_EXPORTS = {
    "ALPHA_S_DEFAULT": "basis", "RbfBasis": "basis",
    "load_cdmp": "json_io", "save_cdmp": "json_io",
    "WEIGHT_METHODS": "model", "CartesianDmp": "model",
    "DmpState": "state", "Rollout": "state", "angular_velocity": "state",
}

__all__ = ["CartesianDmp", "DmpState", "Rollout", "RbfBasis", "ALPHA_S_DEFAULT", "WEIGHT_METHODS",
           "angular_velocity", "load_cdmp", "save_cdmp"]


def __getattr__(name):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
        globals()[name] = value
        return value
    if name.startswith("_"):
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    try:  # a submodule reached as an attribute, as when this file imported them all
        return importlib.import_module(f"{__name__}.{name}")
    except ModuleNotFoundError as exc:
        if exc.name != f"{__name__}.{name}":
            raise
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
