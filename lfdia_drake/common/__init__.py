"""What every layer uses: typed errors (:mod:`.errors`), quaternions
(:mod:`.rotations`), atomic schema-versioned JSON (:mod:`.atomic_io`), the
YAML-against-dataclass schema walker (:mod:`.yaml_schema`) and plotting
helpers (:mod:`.plotting`).

Nothing here knows about demonstrations, DMPs or robots. Plotting needs
matplotlib, imported only when a figure is made; the backend is chosen by
the CLI, never by library code.
"""

from lfdia_drake.common.errors import (  # noqa: F401
    DemonstrationError, HardwareError, InputError, KinematicsError, LfdiaError, LfdiaWarning,
    ModelError, ScenarioError, SchemaError, SegmentationError,
)
