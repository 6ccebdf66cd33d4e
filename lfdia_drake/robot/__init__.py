"""The reproducing robot and its scene (thesis Sections 3.5, 6.1, 6.4):
scenario files (:mod:`.scenario`), UR5e kinematics with the all-branch
closed-form IK and Drake IK (:mod:`.kinematics`), collision queries on a
Drake SceneGraph (:mod:`.collision`) and Cartesian-to-joint motion
generation (:mod:`.motion`).

Poses at this layer: :class:`pydrake.math.RigidTransform` (``X_WF`` and so
on) or 4x4 matrices where a batch is needed. This layer uses
``pydrake.multibody`` and ``pydrake.geometry`` but builds no Drake systems
for simulation.
"""
