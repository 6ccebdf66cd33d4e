"""Drake LeafSystems of lfdia-drake (installed as ``lfdia_drake.systems``).

Each system is a thin wrapper over the NumPy core: named ports declared in
``__init__``, state in the Context, one small calc method per port.
"""
