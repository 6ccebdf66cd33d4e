"""The demonstrator's guidance and the operator interface (thesis Sections
3.4, 3.6.2, 6.2 to 6.4): which non-reproducible voxels to show for the
device's pose, recording, and the interface's state; with several nominal
directions (Section 7.2.3) the direction and IK branch of the device's history
(:mod:`.directions`).
"""
