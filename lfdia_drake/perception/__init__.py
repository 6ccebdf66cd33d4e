"""The scene from sensors (thesis 7.2.4): point clouds of the cell and the
superquadrics recovered from them.

- :mod:`.point_clouds`: the :class:`PointCloud` container and its files
  (ASCII and binary PLY, PCD, NPZ; metres, the camera pose optional).
- :mod:`.segmentation`: bench plane and robot removal, Euclidean clusters.
- :mod:`.superquadric_fit`: one superquadric per object, robust to noise
  and outliers (radial least squares with EMS-style outlier weights).
- :mod:`.scene_fit`: a whole cloud to named shapes in the scenario's
  ``superquadrics:`` format, inflated so that they contain what was seen.
"""
