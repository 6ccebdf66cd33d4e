"""Fingerprints of what a HAP map depends on: the robot, the static scene and the task space.

Computed from the built models, not the files, so a moved include or an
edited comment does not invalidate a map while a changed link length,
collision shape, wall pose or task-space pose does. Dynamic objects are not
part of the scene fingerprint: a map records them as run-time state.
"""

from __future__ import annotations

import hashlib

import numpy as np

#: Arm configurations (rad) at which the robot's body poses are fingerprinted.
_PROBE_Q = np.array([[0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0],
                     [0.3, -1.0, 2.0, -0.5, 1.0, 2.5],
                     [-2.0, -2.5, -1.0, 1.5, -2.0, -1.0]])


def _fmt(a) -> str:
    return np.array2string(np.round(np.asarray(a, dtype=float), 9) + 0.0, precision=9, separator=",",
                           threshold=10**6, floatmode="fixed")


def model_fingerprints(model, task_space) -> dict:
    """``{"robot": sha256, "scene": sha256, "task_space": sha256}`` hex digests.

    ``model`` is a static :class:`~lfdia_drake.robot.collision.CollisionModel`
    (no dynamic objects); ``task_space`` a :class:`.task_space.HapTaskSpace`.
    """
    from pydrake.geometry import Role

    plant, kin = model.plant, model.kinematics
    inspector = model.scene_graph.model_inspector()
    robot_ids = {g for i in model.robot_instances for b in plant.GetBodyIndices(i)
                 for g in plant.GetCollisionGeometriesForBody(plant.get_body(b))}
    robot, scene = hashlib.sha256(), hashlib.sha256()
    for gid in sorted(inspector.GetAllGeometryIds(Role.kProximity), key=inspector.GetName):
        name = inspector.GetName(gid)
        if name.startswith("dynamic::"):
            continue
        shape = repr(inspector.GetShape(gid))
        if gid in robot_ids:
            robot.update(f"{name}|{shape}|{_fmt(inspector.GetPoseInFrame(gid).GetAsMatrix4())}\n".encode())
        else:
            X_WG = inspector.GetPoseInFrame(gid).GetAsMatrix4()
            frame = inspector.GetFrameId(gid)
            if frame != inspector.world_frame_id():
                body = plant.GetBodyFromFrameId(frame)
                X_WG = plant.EvalBodyPoseInWorld(kin.context, body).GetAsMatrix4() @ X_WG
            scene.update(f"{name}|{shape}|{_fmt(X_WG)}\n".encode())
    q_save = plant.GetPositions(kin.context).copy()
    try:
        for q in _PROBE_Q:
            kin.set_positions(q)
            for i in model.robot_instances:
                for b in plant.GetBodyIndices(i):
                    body = plant.get_body(b)
                    robot.update(f"{body.name()}|{_fmt(plant.EvalBodyPoseInWorld(kin.context, body).GetAsMatrix4())}"
                                 .encode())
    finally:
        plant.SetPositions(kin.context, q_save)
    robot.update(f"limits|{_fmt(kin.lower)}|{_fmt(kin.upper)}|frame|{task_space.frame}|"
                 f"{_fmt(kin.tool_transform(task_space.frame).GetAsMatrix4())}".encode())
    return {"robot": robot.hexdigest(), "scene": scene.hexdigest(), "task_space": task_space.digest()}
