"""Guided demonstration's map of reproducible motions (thesis Sections 3.2,
3.3, 3.5): the HAP eps-Gromov-Hausdorff approximation of the UR5e's
task-space-to-joint-space map, the region of reproducible motions R*, its
failure classes and the R*-consistent motion generator.
"""
