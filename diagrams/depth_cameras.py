"""Virtual depth cameras looking at a scenario's cell: Drake's RgbdSensor on the VTK renderer.

:func:`render_point_clouds` builds the scenario's plant (directives, the
robot at its initial configuration, the enabled dynamic objects), places
``n_cameras`` cameras on a circle around ``target`` looking at it, renders
one depth and label image each and turns them into world-frame points.
Sensor effects are options: Gaussian depth noise (m, along the ray),
dropouts (a fraction of pixels lost) and outliers (a fraction of pixels
given a uniformly random depth in the camera's range, as flying pixels
are). The label of every point names the model instance or dynamic object
it came from (ground truth for tests and benchmarks, never for fitting).

Drake's ``RenderEngineVtk`` renders headless on this kind of machine (no
GPU, no display), so no ray caster of our own is needed.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from lfdia_drake.common.errors import InputError
from lfdia_drake.perception.point_clouds import PointCloud

RENDERER = "lfdia_vtk"


@dataclasses.dataclass(frozen=True)
class CameraRig:
    """Cameras on a circle of ``radius_m`` around ``target`` (W, m), ``height_m`` above it.

    ``n_cameras`` (1 to 8) spread evenly from ``azimuth_deg`` (0: on the +x
    side of the target); ``width``, ``height`` pixels, ``fov_y_deg``;
    depths outside ``depth_range_m`` are lost.
    """

    n_cameras: int = 2
    target: tuple = (0.4, -0.3, 0.05)
    radius_m: float = 1.1
    height_m: float = 0.8
    azimuth_deg: float = -90.0
    width: int = 640
    height: int = 480
    fov_y_deg: float = 50.0
    depth_range_m: tuple = (0.2, 3.0)

    def __post_init__(self):
        if not 1 <= int(self.n_cameras) <= 8:
            raise InputError(f"n_cameras must be 1 to 8; got {self.n_cameras!r}")
        if not (0 < self.depth_range_m[0] < self.depth_range_m[1]):
            raise InputError(f"depth_range_m must be 0 < near < far; got {self.depth_range_m!r}")

    def poses(self) -> list:
        """X_WC (4, 4) of every camera; Drake's camera frame: +z forward, +x right, +y down."""
        out = []
        target = np.asarray(self.target, float)
        for k in range(self.n_cameras):
            az = np.radians(self.azimuth_deg + 360.0 * k / self.n_cameras)
            eye = target + [self.radius_m * np.cos(az), self.radius_m * np.sin(az), self.height_m]
            z = (target - eye) / np.linalg.norm(target - eye)
            x = np.cross(z, [0.0, 0.0, 1.0])
            x /= np.linalg.norm(x)
            X = np.eye(4)
            X[:3, :3] = np.column_stack([x, np.cross(z, x), z])
            X[:3, 3] = eye
            out.append(X)
        return out


@dataclasses.dataclass(frozen=True)
class SensorNoise:
    """Depth noise ``sigma_m`` (m), ``dropout`` and ``outliers`` (fractions of pixels), ``seed``."""

    sigma_m: float = 0.0
    dropout: float = 0.0
    outliers: float = 0.0
    seed: int = 0

    def __post_init__(self):
        for name in ("dropout", "outliers"):
            v = getattr(self, name)
            if not 0.0 <= v < 1.0:
                raise InputError(f"{name} must be a fraction in [0, 1); got {v!r}")
        if not 0.0 <= self.sigma_m < 0.1:
            raise InputError(f"sigma_m must be in [0, 0.1) m; got {self.sigma_m!r}")


@dataclasses.dataclass
class RenderedClouds:
    """One :class:`PointCloud` per camera and, per point, the name of what it hit ('' for an outlier)."""

    clouds: list
    labels: list

    def merged(self) -> tuple:
        return PointCloud.merged(self.clouds, source="virtual cameras"), np.concatenate(self.labels)


def _build(scenario, rig: CameraRig):
    from pydrake.geometry import (ClippingRange, DepthRange, DepthRenderCamera, GeometryInstance,
                                  MakeRenderEngineVtk, PerceptionProperties, RenderCameraCore,
                                  RenderEngineVtkParams, RenderLabel, Rgba)
    from pydrake.math import RigidTransform
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.multibody.tree import BodyIndex
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.sensors import CameraInfo, RgbdSensor

    from lfdia_drake.common.rotations import to_rigid_transform
    from lfdia_drake.robot.collision import make_shape
    from lfdia_drake.robot.scenario import add_scenario_models, set_default_state

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    scene_graph.AddRenderer(RENDERER, MakeRenderEngineVtk(RenderEngineVtkParams()))
    instances = add_scenario_models(scenario, plant, Parser(plant))
    plant.Finalize()
    set_default_state(scenario, plant, instances)
    names = {}
    source = scene_graph.RegisterSource("lfdia_dynamic_objects")
    for k, obj in enumerate(o for o in scenario.dynamic_objects if o.enabled):
        gid = scene_graph.RegisterAnchoredGeometry(
            source, GeometryInstance(to_rigid_transform(obj.position, obj.quaternion), make_shape(obj), obj.name))
        props = PerceptionProperties()
        label = 30000 + k  # above any body index, so no model's label is taken
        props.AddProperty("label", "id", RenderLabel(label))
        props.AddProperty("phong", "diffuse", Rgba(0.9, 0.5, 0.1, 1.0))
        scene_graph.AssignRole(source, gid, props)
        names[label] = obj.name
    for b in range(plant.num_bodies()):  # MultibodyPlant labels a body's visuals with its index
        names[b] = plant.GetModelInstanceName(plant.get_body(BodyIndex(b)).model_instance())
    fy = 0.5 * rig.height / np.tan(0.5 * np.radians(rig.fov_y_deg))
    info = CameraInfo(rig.width, rig.height, fy, fy, 0.5 * rig.width - 0.5, 0.5 * rig.height - 0.5)
    near, far = rig.depth_range_m
    camera = DepthRenderCamera(RenderCameraCore(RENDERER, info, ClippingRange(0.5 * near, 2.0 * far), RigidTransform()),
                               DepthRange(near, far))
    sensors = []
    world = plant.GetBodyFrameIdOrThrow(plant.world_body().index())
    for X_WC in rig.poses():
        sensor = builder.AddSystem(RgbdSensor(world, RigidTransform(X_WC), camera))
        builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
        sensors.append(sensor)
    return builder.Build(), sensors, info, names


def _deproject(depth: np.ndarray, info, X_WC: np.ndarray) -> tuple:
    """World points (k, 3) and their pixel indices (k,) of the finite depths of one image.

    The ray of pixel (u, v) goes through image coordinates (u + 0.5, v + 0.5):
    measured on the VTK renderer, noise-free points of a box's faces then lie
    within 0.01 mm of them; at (u, v), as CameraInfo's pinhole model reads,
    they lay half a pixel's footprint (about 1 mm at 1.2 m) off, and every fit
    with them (tests/test_perception.py::test_rendered_points_lie_on_the_rendered_box).
    """
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w]
    ok = np.isfinite(depth) & (depth > 0)
    d = depth[ok]
    p_C = np.stack([(u[ok] + 0.5 - info.center_x()) * d / info.focal_x(),
                    (v[ok] + 0.5 - info.center_y()) * d / info.focal_y(), d], axis=1)
    return p_C @ X_WC[:3, :3].T + X_WC[:3, 3], np.flatnonzero(ok.ravel())


def render_point_clouds(scenario, *, rig: CameraRig = CameraRig(), noise: SensorNoise = SensorNoise()
                        ) -> RenderedClouds:
    """Depth images of ``scenario`` from ``rig``'s cameras as world point clouds (see the module docstring)."""
    diagram, sensors, info, names = _build(scenario, rig)
    context = diagram.CreateDefaultContext()
    rng = np.random.default_rng(noise.seed)
    near, far = rig.depth_range_m
    clouds, labels = [], []
    for sensor, X_WC in zip(sensors, rig.poses()):
        sc = sensor.GetMyContextFromRoot(context)
        depth = np.array(sensor.depth_image_32F_output_port().Eval(sc).data, dtype=float)[..., 0]
        label = np.array(sensor.label_image_output_port().Eval(sc).data)[..., 0].ravel()
        depth[~((depth >= near) & (depth <= far))] = np.nan
        hit = np.isfinite(depth)
        if noise.sigma_m > 0:
            depth = depth + rng.normal(0.0, noise.sigma_m, depth.shape)
        flying = hit & (rng.random(depth.shape) < noise.outliers)
        depth[flying] = rng.uniform(near, far, int(flying.sum()))
        depth[rng.random(depth.shape) < noise.dropout] = np.nan
        p_W, pixels = _deproject(depth, info, X_WC)
        names_of = np.array([names.get(int(k), "") for k in label[pixels]], dtype=object)
        names_of[flying.ravel()[pixels]] = ""
        clouds.append(PointCloud(p_W, X_WC=X_WC, source=f"virtual camera {len(clouds) + 1}"))
        labels.append(names_of)
    return RenderedClouds(clouds=clouds, labels=labels)
