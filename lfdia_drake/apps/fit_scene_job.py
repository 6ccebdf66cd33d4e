"""``lfdia fit-scene``: superquadrics of a cell from its point cloud (thesis 7.2.4).

The cloud is either rendered from the scenario by virtual depth cameras
(:mod:`lfdia_drake.diagrams.depth_cameras`, with sensor noise as options)
or read from a file (PLY, PCD, NPZ). With a scenario the robot's points are
removed by its covering spheres at the scenario's initial configuration and
objects are named after the scenario's hand-written shapes.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from lfdia_drake.perception.scene_fit import SceneFit, fit_scene, write_shapes


@dataclasses.dataclass
class FitSceneResult:
    scene: SceneFit
    source: str
    n_points: int
    plots: list


def scenario_with_fitted_shapes(scenario, entries):
    """``scenario`` with its world-frame obstacle superquadrics replaced by the fitted ``entries``.

    An entry named like a hand-written obstacle replaces it (so the gains
    given for that name apply to the fitted shape), and so do the parts of
    a split object (``part_of``) together; other entries are added; hand-written obstacles no entry names stay. End-effector shapes
    and the collision geometry (what verification measures against) are
    the scenario's own.
    """
    import dataclasses

    from lfdia_drake.robot.scenario import Superquadric

    fitted = {e["name"]: Superquadric(name=e["name"], role="obstacle", a=float(e["a"]), b=float(e["b"]),
                                      c=float(e["c"]), eps1=float(e["eps1"]), eps2=float(e["eps2"]),
                                      position=[float(v) for v in e["position"]],
                                      quaternion=[float(v) for v in e.get("quaternion", [1.0, 0.0, 0.0, 0.0])])
              for e in entries}
    replaced = set(fitted) | {e["part_of"] for e in entries if e.get("part_of")}  # a split object's parts replace it
    kept = [s for s in scenario.superquadrics if not (s.role == "obstacle" and s.frame == "world" and s.name in replaced)]
    return dataclasses.replace(scenario, superquadrics=kept + list(fitted.values()))


def scenario_with_fitted_dynamic_objects(scenario, entries):
    """``(scenario, replaced)``: the scenario's dynamic objects that fitted ``entries`` name, in their place.

    A dynamic object is a Drake primitive (the HAP map's run-time checks and
    the GUI's view take it as it is): the entry of its name becomes the
    smallest primitive of the object's own kind, in the entry's frame, that
    contains the fitted (inflated) superquadric
    (:func:`lfdia_drake.perception.enclosing.enclosing_primitive`); the
    parts of a split object (``part_of``) together become one in the
    object's written orientation, holding the corners of every part's box.
    ``enabled`` stays as written. ``replaced`` lists the new objects.
    """
    from lfdia_drake.perception.enclosing import enclosing_primitive, enclosing_union

    out, replaced = [], []
    for obj in scenario.dynamic_objects:
        mine = [e for e in entries if e.get("part_of") == obj.name] or [e for e in entries if e["name"] == obj.name]
        if not mine:
            out.append(obj)
            continue
        shapes = [([float(e["a"]), float(e["b"]), float(e["c"])], [float(e["eps1"]), float(e["eps2"])],
                   [float(v) for v in e["position"]], [float(v) for v in e.get("quaternion", [1.0, 0.0, 0.0, 0.0])])
                  for e in mine]
        if len(shapes) == 1:
            size, position, quaternion = enclosing_primitive(obj.shape, *shapes[0])
        else:
            size, position, quaternion = enclosing_union(obj.shape, shapes, obj.quaternion)
        new = dataclasses.replace(obj, size=size, position=position, quaternion=quaternion)
        out.append(new)
        replaced.append(new)
    return dataclasses.replace(scenario, dynamic_objects=out), replaced


def reference_positions(scenario, collision=None) -> dict:
    """Centres (m, W) of what the scenario puts in the cell, by name: its hand-written obstacle
    superquadrics, its dynamic objects, then (given its ``collision`` model) every model the directives
    add that is not the robot (welded or free: the dice, the jig), at the centre of its collision
    geometries in the default state."""
    refs = {s.name: s.position for s in scenario.superquadrics if s.role == "obstacle" and s.frame == "world"}
    refs.update({o.name: o.position for o in scenario.dynamic_objects if o.enabled and o.name not in refs})
    if collision is not None:
        for name, centre in model_centres(collision).items():
            refs.setdefault(name, centre)
    return refs


def model_centres(collision) -> dict:
    """Mean world position (m) of the collision geometries of every non-robot model instance of a
    :class:`~lfdia_drake.robot.collision.CollisionModel` above the bench top (W z = 0), by model name."""
    from pydrake.multibody.tree import ModelInstanceIndex

    plant = collision.plant
    context = plant.CreateDefaultContext()
    inspector = collision.scene_graph.model_inspector()
    robot = {int(i) for i in collision.robot_instances}
    out = {}
    for k in range(2, plant.num_model_instances()):  # 0 world, 1 default
        instance = ModelInstanceIndex(k)
        if k in robot:
            continue
        centres = []
        for b in plant.GetBodyIndices(instance):
            body = plant.get_body(b)
            X_WB = plant.EvalBodyPoseInWorld(context, body)
            centres += [(X_WB @ inspector.GetPoseInFrame(g)).translation()
                        for g in plant.GetCollisionGeometriesForBody(body)]
        # the workbench's centre is below its top (W z = 0): it is the plane, never an object of the cloud
        if centres and np.mean(centres, axis=0)[2] > 0.0:
            out[plant.GetModelInstanceName(instance)] = [float(v) for v in np.mean(centres, axis=0)]
    return out


def robot_spheres_of(scenario, collision=None):
    """(centres (G, 3), radii (G,)) of the robot's covering spheres at the scenario's initial configuration."""
    from lfdia_drake.hap.bounding import RobotSpheres
    from lfdia_drake.robot.collision import CollisionModel

    spheres = RobotSpheres(collision if collision is not None else CollisionModel(scenario))
    return spheres.centres(np.asarray(scenario.initial_position, float)[None])[0], spheres.radius


def views_of(clouds) -> list:
    """The clouds that know their camera's pose as :class:`~lfdia_drake.perception.free_space.View` s."""
    from lfdia_drake.perception.free_space import View

    return [View(c.p_W, c.X_WC[:3, 3]) for c in clouds if c.X_WC is not None and len(c)]


def run_fit_scene(*, scenario=None, cloud=None, rig=None, noise=None, noise_m: float = 0.002, out=None,
                  plots_dir=None, progress=print, priors: bool = True) -> FitSceneResult:
    """Fit the scene of ``cloud`` (a PointCloud) or of ``scenario`` rendered by ``rig`` with ``noise``.

    With ``priors`` the fits use the free space of every view that knows its
    camera (all virtual cameras; a file with a viewpoint) and the bench
    plane objects stand on; without, the points alone.
    """
    if cloud is None:
        from lfdia_drake.diagrams.depth_cameras import CameraRig, SensorNoise, render_point_clouds

        rig, noise = rig or CameraRig(), noise or SensorNoise()
        progress(f"rendering {rig.n_cameras} virtual depth camera(s) of scenario '{scenario.name}'")
        rendered = render_point_clouds(scenario, rig=rig, noise=noise)
        cloud, _ = rendered.merged()
        views = views_of(rendered.clouds)
        noise_m = max(noise_m, noise.sigma_m)
    else:
        views = views_of([cloud])
    spheres, refs = None, None
    if scenario is not None:
        from lfdia_drake.robot.collision import CollisionModel

        collision = CollisionModel(scenario)
        spheres, refs = robot_spheres_of(scenario, collision), reference_positions(scenario, collision)
    progress(f"segmenting {len(cloud)} points" + (f" (free space of {len(views)} view(s))" if priors and views else ""))
    scene = fit_scene(cloud.p_W, robot_spheres=spheres, references=refs, noise_m=noise_m, progress=progress,
                      views=views, visibility=priors, support=priors)
    if out is not None:
        write_shapes(out, scene, source=cloud.source)
    plots = plot_scene(scene, plots_dir) if plots_dir is not None else []
    return FitSceneResult(scene=scene, source=cloud.source, n_points=len(cloud), plots=plots)


def plot_scene(scene: SceneFit, folder) -> list:
    """One PNG per object: its points and the fitted (inflated) surface, three views."""
    from pathlib import Path

    import matplotlib.pyplot as plt

    from lfdia_drake.fields.superquadric import Superquadric

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for obj in scene.objects:
        s = obj.shape
        surface = Superquadric.make(s.radii, s.eps, s.p_WS, s.q_WS).surface_points(24, 48).reshape(-1, 3)
        fig, axes = plt.subplots(1, 3, figsize=(12, 4))
        for ax, (i, j), title in zip(axes, [(0, 1), (0, 2), (1, 2)], ["top (x-y)", "front (x-z)", "side (y-z)"]):
            ax.plot(surface[:, i], surface[:, j], ",", color="tab:orange", label="fitted surface")
            ax.plot(obj.points[:, i], obj.points[:, j], ".", ms=1.5, color="tab:blue", label="cloud")
            ax.set_aspect("equal")
            ax.set_title(title)
            ax.set_xlabel("xyz"[i] + " (m)")
            ax.set_ylabel("xyz"[j] + " (m)")
        axes[0].legend(loc="upper right", fontsize="small", markerscale=6)
        fig.suptitle(f"{obj.name}: {len(obj.points)} points, RMS radial residual {obj.fit.rms_radial_m * 1e3:.2f} mm")
        fig.tight_layout()
        path = folder / f"fit_{obj.name}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        written.append(path)
    return written
