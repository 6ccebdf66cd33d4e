"""lfdia-drake: learning from demonstration for industrial assembly on Drake.

The numerical core (quaternions, CDMPs, demonstrations, superquadrics, MTM
skills) lives in this package and imports without building a Diagram; Drake
systems are in :mod:`lfdia_drake.systems`, diagram builders in
:mod:`lfdia_drake.diagrams`, robot and scene models in
:mod:`lfdia_drake.models`.
"""

__version__ = "0.1.0"
