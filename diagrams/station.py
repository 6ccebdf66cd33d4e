"""The station: the UR5e, its RG6 gripper and the scene as one Diagram.

``MakeStation(scenario, *, meshcat=None, hardware=False)`` follows
RussTedrake/manipulation's ``MakeHardwareStation``: the same port names for
the simulated and (later) the real arm, so controllers and reproduction
diagrams do not care which one they drive. The ports are listed in
:data:`STATION_PORTS`.

Simulated station
-----------------
- MultibodyPlant (discrete, ``scenario.plant_time_step``, point contact, SAP "lagged"
  contact approximation) + SceneGraph built from the scenario's
  directives; enabled dynamic objects become anchored scene geometry.
- The arm is position-commanded with Drake's PD-controlled joint actuators
  (gains from the URDF's ``drake:controller_gains``) plus model-based
  gravity compensation (Drake's ``InverseDynamics`` in gravity mode on the
  same plant) as feed-forward. Why this and not an
  InverseDynamicsController: SAP integrates the PD terms implicitly, so the
  stiff position loop of a UR controller is stable at a 1 ms step; torque
  limits of the URDF clamp it like the real drives; there is no separate
  controller plant to keep in sync with the gripper payload; and the
  command is a joint position, exactly what UR RTDE ``servoJ`` takes.
  Desired velocities come from a discrete derivative of the commanded
  positions (``StateInterpolatorWithDiscreteDerivative``).
- The gripper opening command w (m) sets each finger's desired position to
  w / 2 (PD actuators, 60 N force limit per finger).

Simulated workpiece (optional, ``workpiece=WorkpieceSetup(...)``): the
8 cm dice (``workcell/dice.sdf``) as a free body resting at its start pose
and the jig (``workcell/jig.sdf``) welded so that its recess frame is at
the assembly point. The grasp is a SAP weld constraint between the
gripper's base link and the dice at the nominal grasp pose, inactive until
:class:`lfdia_drake.diagrams.grasp.GraspLatch` switches it on (fingers
closed, the dice between them) and off again (fingers opened). Why a weld
and not friction: with point contact two box fingers touch the box dice at
one point each, and nothing resists a turn about the line through the two
points (point contact has no torsional friction), so the dice would swing
in the fingers on the move and land tilted (reasoned, not simulated);
hydroelastic patches would resist it, at a cost per step the 5x real-time
target leaves no room for (not tried). The dice collides through eight
corner spheres, which the fingers pass between: they close to the
commanded width inside its volume while the weld holds it.

Hardware station
----------------
``hardware=True`` builds the UR RTDE station of
:mod:`lfdia_drake.diagrams.hardware_station` on ``robot_ip`` (ur_rtde's
receive, control and IO interfaces; servoJ at 500 Hz with clamping and
watchdogs). It exports the same :data:`STATION_PORTS`, plus the outputs
``ur5e.position_sent`` (the clamped command actually streamed),
``ur5e.tcp_pose_measured``, ``ur5e.tcp_wrench_measured`` and ``ur5e.status``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from lfdia_drake.common import rotations as rot
from lfdia_drake.common.errors import HardwareError, InputError
from lfdia_drake.robot.scenario import Scenario, add_scenario_models, set_default_state, validate_scenario

if TYPE_CHECKING:
    from pydrake.math import RigidTransform

#: name -> (direction, size, meaning with unit); both branches export these.
STATION_PORTS = {
    "ur5e.position": ("input", 6, "commanded joint positions, rad"),
    "gripper.command": ("input", 1, "commanded finger opening, m (0..0.16)"),
    "ur5e.position_measured": ("output", 6, "measured joint positions, rad"),
    "ur5e.velocity_estimated": ("output", 6, "joint velocities, rad/s"),
    "gripper.state": ("output", 2, "finger opening, m, and its rate, m/s"),
}


#: Edge of the simulated dice, m (workcell/dice.sdf).
DICE_EDGE_M = 0.08


#: Penetration of the dice into a scenario object tolerated, m (resting on a surface is contact, not penetration).
WORKPIECE_PENETRATION_TOL_M = 1e-3


def _half_extents(obj) -> np.ndarray:
    """Half extents (3,) m of the box around a scenario DynamicObject, in its own frame."""
    size = np.asarray(obj.size, float)
    if obj.shape == "box":
        return size / 2.0
    r = size[0]
    if obj.shape == "sphere":
        return np.full(3, r)
    half_z = size[1] / 2.0 + (r if obj.shape == "capsule" else 0.0)
    return np.array([r, r, half_z])


def check_workpiece_clear(X_WWorkpiece, scenario, *, what: str = "the workpiece") -> None:
    """InputError unless the dice (edge :data:`DICE_EDGE_M`) at ``X_WWorkpiece`` (``(p, q)``, as the
    task's objects and the relocation give it, before the station converts it) stays out of the
    scenario's enabled dynamic objects (the block of ``pick_place_example``): the station would start
    with the two interpenetrating and the contact solver throw the dice out.

    The test separates along the object's axes with the dice's extent along each; for the
    rounded shapes their bounding box stands in (a stricter test).
    """
    p_WD, q_WD = X_WWorkpiece
    R_WD = rot.to_rotation_matrix(q_WD)
    for obj in scenario.dynamic_objects:
        if not obj.enabled:
            continue
        R_WO = rot.to_rotation_matrix(rot.normalize(np.asarray(obj.quaternion, float)))
        p_OD = R_WO.T @ (np.asarray(p_WD, float) - np.asarray(obj.position, float))
        extent = np.abs(R_WO.T @ R_WD).sum(axis=1) * DICE_EDGE_M / 2.0  # the dice along the object's axes
        depth = _half_extents(obj) + extent - np.abs(p_OD)
        if np.all(depth > WORKPIECE_PENETRATION_TOL_M):
            raise InputError(f"{what} at {np.round(np.asarray(p_WD, float), 4).tolist()} m would penetrate "
                             f"'{obj.name}' of scenario '{scenario.name}' by {depth.min() * 1e3:.0f} mm "
                             f"(the {DICE_EDGE_M * 100:.0f} cm dice inside the {obj.shape}); move it clear")


@dataclass(frozen=True)
class WorkpieceSetup:
    """Poses of the simulated workpiece, each a RigidTransform.

    ``X_WWorkpiece``: the dice centre at the start (resting on the bench);
    ``X_WAssembly``: the jig's recess floor centre (the assembly point);
    ``X_GWorkpiece``: the dice in the gripper base frame G (= the flange)
    while grasped, the pose the weld holds.
    """

    X_WWorkpiece: RigidTransform
    X_WAssembly: RigidTransform
    X_GWorkpiece: RigidTransform


def MakeStation(scenario: Scenario, *, meshcat=None, hardware: bool = False, workpiece: WorkpieceSetup | None = None,
                robot_ip: str | None = None, rtde_config=None, gripper=None, movable=()):
    """Build the station Diagram of a scenario.

    Parameters
    ----------
    scenario : Scenario
        Robot, gripper, scene directives, dynamic objects, time step.
    meshcat : pydrake.geometry.Meshcat, optional
        If given, a MeshcatVisualizer (illustration role) is added.
    hardware : bool
        False: simulated station. True: the UR RTDE station on ``robot_ip``.
    workpiece : WorkpieceSetup, optional
        Simulate the dice (free body, grasp weld) and the jig (simulated only).
    robot_ip : str
        The controller's address (hardware only; ``lfdia ur-sim`` for a stand-in).
    rtde_config : RtdeStationConfig, optional
        servoJ, limit, watchdog and timeout parameters (hardware only).
    gripper : Gripper, optional
        Replaces the default digital-output gripper driver (hardware only).
    movable : names of dynamic objects that a caller moves at run time
        (simulated only; ``lfdia ur-sim --move``): free bodies of their own
        model instance ``dynamic::NAME`` instead of anchored geometry, posed
        by the caller (``SetFreeBodyPose``) every step.

    Returns
    -------
    Diagram
        Named "station", with the ports of :data:`STATION_PORTS`; its plant
        is the subsystem named "plant".
    """
    if hardware:
        if not robot_ip:
            raise HardwareError("MakeStation(hardware=True) needs robot_ip, the UR controller's address")
        if meshcat is not None or workpiece is not None:
            raise HardwareError("MakeStation(hardware=True): meshcat and workpiece apply to the simulated station only")
        from lfdia_drake.diagrams.hardware_station import MakeHardwareStation

        validate_scenario(scenario, where=f"scenario '{scenario.name}'")
        return MakeHardwareStation(scenario, robot_ip=robot_ip, config=rtde_config, gripper=gripper)
    if robot_ip is not None or rtde_config is not None or gripper is not None:
        raise HardwareError("MakeStation: robot_ip, rtde_config and gripper apply to hardware=True only")
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
    from pydrake.multibody.parsing import Parser
    from pydrake.systems.controllers import InverseDynamics
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import Demultiplexer, MatrixGain, StateInterpolatorWithDiscreteDerivative

    validate_scenario(scenario, where=f"scenario '{scenario.name}'")
    builder = DiagramBuilder()
    # point contact said outright: no model declares hydroelastic properties, so Drake's default
    # (hydroelastic with fallback) computed the same point contacts bit for bit, at 0.3-0.8 s more
    # CPU per 29 s example run (its hydroelastic pass over every geometry pair)
    config = MultibodyPlantConfig(time_step=scenario.plant_time_step, discrete_contact_approximation="lagged",
                                  contact_model="point")
    plant, scene_graph = AddMultibodyPlant(config, builder)
    instances = add_scenario_models(scenario, plant, Parser(plant))
    _add_dynamic_objects(scenario, plant, movable=movable)
    if workpiece is not None:
        _add_workpiece(plant, instances.gripper, workpiece)
    plant.Finalize()
    set_default_state(scenario, plant, instances)
    arm, gripper = instances.robot, instances.gripper
    dt = scenario.plant_time_step

    # arm: commanded positions -> desired state of the PD actuators
    interp = builder.AddSystem(StateInterpolatorWithDiscreteDerivative(6, dt, suppress_initial_transient=True))
    interp.set_name("ur5e.desired_state")
    builder.Connect(interp.get_output_port(), plant.get_desired_state_input_port(arm))
    builder.ExportInput(interp.get_input_port(), "ur5e.position")

    # gravity compensation as feed-forward actuation of every instance
    gravity = builder.AddSystem(InverseDynamics(plant, InverseDynamics.InverseDynamicsMode.kGravityCompensation))
    gravity.set_name("gravity_compensation")
    builder.Connect(plant.get_state_output_port(), gravity.get_input_port_estimated_state())
    for instance in (arm, gripper):
        if instance is None or plant.num_actuators(instance) == 0:
            continue
        select = builder.AddSystem(MatrixGain(_actuation_selector(plant, instance)))
        select.set_name(f"{plant.GetModelInstanceName(instance)}.gravity_feedforward")
        builder.Connect(gravity.get_output_port_generalized_force(), select.get_input_port())
        builder.Connect(select.get_output_port(), plant.get_actuation_input_port(instance))

    demux = builder.AddSystem(Demultiplexer([6, 6]))
    demux.set_name("ur5e.state_split")
    builder.Connect(plant.get_state_output_port(arm), demux.get_input_port())
    builder.ExportOutput(demux.get_output_port(0), "ur5e.position_measured")
    builder.ExportOutput(demux.get_output_port(1), "ur5e.velocity_estimated")

    if gripper is not None and plant.num_actuators(gripper) == 2:
        # opening w -> finger positions (w/2, w/2), velocities 0
        command = builder.AddSystem(MatrixGain(np.array([[0.5], [0.5], [0.0], [0.0]])))
        command.set_name("gripper.desired_state")
        builder.Connect(command.get_output_port(), plant.get_desired_state_input_port(gripper))
        builder.ExportInput(command.get_input_port(), "gripper.command")
        state = builder.AddSystem(MatrixGain(np.array([[1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.0]])))
        state.set_name("gripper.state_measured")
        builder.Connect(plant.get_state_output_port(gripper), state.get_input_port())
        builder.ExportOutput(state.get_output_port(), "gripper.state")
    else:
        _export_absent_gripper(builder)

    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role

        MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, MeshcatVisualizerParams(role=Role.kIllustration))

    diagram = builder.Build()
    diagram.set_name("station")
    return diagram


def station_plant(station):
    """The MultibodyPlant inside a simulated station."""
    return station.GetSubsystemByName("plant")


def _actuation_selector(plant, instance) -> np.ndarray:
    """Matrix mapping the plant's generalized forces to ``instance``'s actuators."""
    idx = plant.GetJointActuatorIndices(instance)
    S = np.zeros((len(idx), plant.num_velocities()))
    for row, a in enumerate(idx):
        joint = plant.get_joint_actuator(a).joint()
        S[row, joint.velocity_start()] = 1.0
    return S


def _add_dynamic_objects(scenario: Scenario, plant, movable=()) -> None:
    """Register the enabled dynamic objects as anchored scene geometry (the ``movable`` ones as free bodies)."""
    from pydrake.geometry import ProximityProperties
    from pydrake.math import RigidTransform
    from pydrake.multibody.tree import SpatialInertia

    from lfdia_drake.robot.collision import make_shape
    from lfdia_drake.common.rotations import to_rigid_transform

    unknown = set(movable) - {o.name for o in scenario.dynamic_objects if o.enabled}
    if unknown:
        raise InputError(f"movable objects {sorted(unknown)}: not enabled dynamic objects of scenario '{scenario.name}'")
    for obj in scenario.dynamic_objects:
        if not obj.enabled:
            continue
        X_WO = to_rigid_transform(obj.position, obj.quaternion)
        shape = make_shape(obj)
        body, X_BO = plant.world_body(), X_WO
        if obj.name in movable:  # posed by the caller each step: the inertia only keeps the solver sane
            body = plant.AddRigidBody(obj.name, plant.AddModelInstance(f"dynamic::{obj.name}"),
                                      SpatialInertia.SolidBoxWithMass(10.0, 0.1, 0.1, 0.1))
            plant.SetDefaultFreeBodyPose(body, X_WO)
            X_BO = RigidTransform()
        plant.RegisterCollisionGeometry(body, X_BO, shape, f"dynamic::{obj.name}", ProximityProperties())
        plant.RegisterVisualGeometry(body, X_BO, shape, f"dynamic::{obj.name}", np.array([0.9, 0.5, 0.1, 1.0]))


def _export_absent_gripper(builder) -> None:
    """Keep the port set when the scenario has no gripper: command ignored, state zero."""
    from pydrake.systems.primitives import ConstantVectorSource, PassThrough

    sink = builder.AddSystem(PassThrough(1))
    sink.set_name("gripper.absent")
    builder.ExportInput(sink.get_input_port(), "gripper.command")
    zero = builder.AddSystem(ConstantVectorSource(np.zeros(2)))
    builder.ExportOutput(zero.get_output_port(), "gripper.state")


def _add_workpiece(plant, gripper, setup: WorkpieceSetup) -> None:
    """Free dice, welded jig and the (inactive) grasp weld constraint."""
    from pydrake.math import RigidTransform
    from pydrake.multibody.parsing import Parser

    from lfdia_drake.models import MODELS_DIR

    if gripper is None:
        raise InputError("a simulated workpiece needs a gripper in the scenario")
    dice = Parser(plant, "workpiece").AddModels(str(MODELS_DIR / "workcell" / "dice_free.sdf"))[0]
    jig = Parser(plant, "assembly").AddModels(str(MODELS_DIR / "workcell" / "jig.sdf"))[0]
    body = plant.GetBodyByName("dice", dice)
    plant.SetDefaultFloatingBaseBodyPose(body, setup.X_WWorkpiece)
    recess = plant.GetFrameByName("recess", jig)
    X_JR = recess.GetFixedPoseInBodyFrame()
    plant.WeldFrames(plant.world_frame(), plant.GetBodyByName("jig", jig).body_frame(),
                     setup.X_WAssembly @ X_JR.inverse())
    base = plant.GetBodyByName("rg6_base_link", gripper)
    plant.AddWeldConstraint(base, setup.X_GWorkpiece, body, RigidTransform())
