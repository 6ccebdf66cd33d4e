"""Diagram builders of lfdia-drake (installed as ``lfdia_drake.diagrams``)."""
