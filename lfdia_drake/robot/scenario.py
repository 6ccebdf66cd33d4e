"""Scenario files: which robot, which scene, which shapes, which task space.

A scenario is a YAML file loaded with Drake's ``yaml_load_typed`` into the
dataclasses below (the style of RussTedrake/manipulation's ``Scenario``).
It names the arm and gripper model instances, the model directives that
build the scene (``package://lfdia_drake_models/...`` URLs), objects that
can be added and removed at run time (:class:`DynamicObject`), the
superquadric approximations used by the collision-avoiding CDMPs
(:class:`Superquadric`, data only here) and optionally the HAP task space
(:class:`TaskSpace`).

The world frame W is the scene frame of thesis Table B.5 (z up, z = 0 on
the bench top); lengths are in m, angles in rad, quaternions (w, x, y, z).

Loading checks the file against the schema before Drake parses it, so a
typo or a wrong type is reported with file, line and field path, e.g.
``wall.yaml:12:5: superquadrics[1].epsilon1: unknown field``; semantic
checks (roles, positive sizes, known shapes) name the field and the value.
"""

# No "from __future__ import annotations": yaml_load_typed reads the field
# types of the dataclasses at run time.

import dataclasses
import math
import typing
from dataclasses import field
from pathlib import Path
from typing import List, Optional

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.parsing import ModelDirective

from lfdia_drake.common.skill_names import ROLES as SKILL_ROLES
from lfdia_drake.common.errors import ScenarioError
from lfdia_drake.common.yaml_schema import check_yaml_against_schema

#: Roles a superquadric can play (thesis Chapter 5, Table B.5).
SUPERQUADRIC_ROLES = ("obstacle", "workspace", "goal", "end_effector")
#: Frames a superquadric pose can be given in.
SUPERQUADRIC_FRAMES = ("world", "flange")
#: Primitive shapes of dynamic objects and the length of their ``size``.
DYNAMIC_SHAPES = {"box": 3, "cylinder": 2, "capsule": 2, "sphere": 1}
#: Frames whose pose a task space describes.
TOOL_FRAMES = ("flange", "tcp", "workpiece")

HOME_POSITION = [0.0, -1.5707963267948966, 1.5707963267948966, -1.5707963267948966, -1.5707963267948966, 0.0]


@dataclasses.dataclass
class Superquadric:
    """Superquadric approximation of a scene object (thesis eq. 5.1).

    Semi-axes ``a, b, c`` (m) along the shape's x, y, z; shape exponents
    ``eps1`` (north-south) and ``eps2`` (east-west); pose ``position``
    (m) and ``quaternion`` (w, x, y, z) of the shape frame S in ``frame``
    ("world" = W, "flange" = the tool flange, for end-effector shapes such
    as Table B.5's ``x_TCP + 0.27 z``). ``skills`` lists the MTM skills the
    shape applies to (empty: all).
    """

    name: str = ""
    role: str = "obstacle"
    a: float = 0.1
    b: float = 0.1
    c: float = 0.1
    eps1: float = 1.0
    eps2: float = 1.0
    position: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    quaternion: List[float] = field(default_factory=lambda: [1.0, 0.0, 0.0, 0.0])
    frame: str = "world"
    skills: List[str] = field(default_factory=list)


@dataclasses.dataclass
class DynamicObject:
    """A primitive collision object that can appear or vanish at run time.

    ``shape`` is one of box (``size`` = full x, y, z lengths), cylinder or
    capsule (``size`` = radius, length along z) or sphere (``size`` =
    radius), all m. Pose of the object frame O in W: ``position`` (m),
    ``quaternion`` (w, x, y, z). ``enabled`` objects are in the scene from
    the start.
    """

    name: str = ""
    shape: str = "box"
    size: List[float] = field(default_factory=lambda: [0.1, 0.1, 0.1])
    position: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    quaternion: List[float] = field(default_factory=lambda: [1.0, 0.0, 0.0, 0.0])
    enabled: bool = True


@dataclasses.dataclass
class TaskSpace:
    """Discretised task space of HAP (thesis Section 3.3, Fig. 3.3b).

    Positions form the grid ``lower + k * step`` (m, W frame) up to
    ``upper`` inclusive; every position is combined with every orientation
    in ``orientations`` (w, x, y, z, W frame). ``frame`` is the tool frame
    whose pose is meant: "flange", "tcp" or "workpiece".

    In a scenario's ``task_spaces`` list (several nominal directions,
    thesis Section 7.2.3) each entry has a ``name`` and a nominal
    ``direction``: the tool z axis in W (normalised; default the z axis of
    the first orientation). The guidance view chooses the entry whose
    direction is nearest the device's forward axis (with hysteresis).
    """

    lower: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    upper: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    step: float = 0.1
    orientations: List[np.ndarray] = field(default_factory=lambda: [np.array([0.0, 1.0, 0.0, 0.0])])
    frame: str = "flange"
    name: str = ""
    direction: List[float] = field(default_factory=list)

    def positions(self) -> np.ndarray:
        """Grid positions, shape (n, 3), m; x varies slowest, z fastest."""
        axes = []
        for lo, hi in zip(self.lower, self.upper):
            n = int(math.floor((hi - lo) / self.step + 1e-9)) + 1
            axes.append(lo + self.step * np.arange(n))
        grid = np.meshgrid(*axes, indexing="ij")
        return np.stack([g.ravel() for g in grid], axis=-1)

    def quaternions(self) -> np.ndarray:
        """Unit orientations, shape (m, 4), (w, x, y, z)."""
        q = np.asarray(self.orientations, dtype=float)
        return q / np.linalg.norm(q, axis=-1, keepdims=True)


@dataclasses.dataclass
class HapSettings:
    """Parameters of the HAP map of the task space (thesis Section 3.3; see
    :class:`lfdia_drake.hap.HapParameters` for their meaning and units)."""

    eps_rad: float = 1.0
    ball_radius_m: float = 0.16
    interpolation_step_rad: float = 0.1
    n_subspaces: int = 5
    n_roots: int = 5
    c_max: float = 5.0
    zeta: float = 6.0
    seed: int = 0
    clearance_margin_m: float = 0.005
    eps_scope: str = "same_orientation"


@dataclasses.dataclass
class Scenario:
    """Everything a station, a collision model or HAP needs about a setup.

    ``robot`` and ``gripper`` are model-instance names the ``directives``
    add ("" for no gripper). ``initial_position`` (rad, 6) and
    ``initial_gripper_opening`` (m) are the plant's default state;
    ``workpiece_offset`` (m, flange frame) locates a grasped workpiece
    (thesis Section 6.2: about 0.27 m along the tool axis);
    ``plant_time_step`` (s) is the simulated station's step. ``task_space``
    is the one-direction form of the HAP task space; ``task_spaces`` lists
    several, one per nominal direction (:func:`task_spaces_of`); a scenario
    has at most one of the two.
    """

    name: str = ""
    description: str = ""
    robot: str = "ur5e"
    gripper: str = "rg6"
    directives: List[ModelDirective] = field(default_factory=list)
    initial_position: List[float] = field(default_factory=lambda: list(HOME_POSITION))
    initial_gripper_opening: float = 0.08
    workpiece_offset: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.27])
    plant_time_step: float = 0.001
    dynamic_objects: List[DynamicObject] = field(default_factory=list)
    superquadrics: List[Superquadric] = field(default_factory=list)
    task_space: Optional[TaskSpace] = None
    task_spaces: List[TaskSpace] = field(default_factory=list)
    hap: Optional[HapSettings] = None


def scenarios_dir() -> Path:
    """Directory of the scenarios shipped with the models package."""
    from lfdia_drake.models import MODELS_DIR

    return MODELS_DIR / "scenarios"


def builtin_scenarios() -> list[str]:
    """Names of the shipped scenarios (file stems in :func:`scenarios_dir`)."""
    return sorted(p.stem for p in scenarios_dir().glob("*.yaml"))


def load_builtin_scenario(name: str) -> Scenario:
    """Load a shipped scenario by name, e.g. ``"lfdia_validation"``."""
    path = scenarios_dir() / f"{name}.yaml"
    if not path.is_file():
        raise ScenarioError(f"no built-in scenario named '{name}' (available: {', '.join(builtin_scenarios())})")
    return load_scenario(path)


def load_scenario(filename=None, *, text: str | None = None, name: str | None = None) -> Scenario:
    """Load and check a scenario from a YAML file or string.

    Parameters
    ----------
    filename : str or Path, optional
        YAML file; exactly one of ``filename`` and ``text`` is given.
    text : str, optional
        YAML text.
    name : str, optional
        If given, the file maps scenario names to scenarios and this one is
        loaded (manipulation's ``LoadScenario(..., scenario_name=...)``).

    Raises
    ------
    ScenarioError
        Unreadable or malformed YAML, unknown fields, wrong types, unknown
        scenario names, invalid values; the message says where.
    """
    if (filename is None) == (text is None):
        raise ScenarioError("load_scenario needs exactly one of filename= and text=")
    source = "<text>" if filename is None else str(filename)
    if filename is not None:
        from lfdia_drake.common.inputs import read_input_text

        try:
            text = read_input_text(filename, what="scenario file", error=ScenarioError)
        except OSError as exc:
            raise ScenarioError(f"{source}: cannot read scenario file ({exc.strerror})") from None
        except UnicodeDecodeError:
            raise ScenarioError(f"{source}: not a text (UTF-8) file") from None
    try:
        root = yaml.compose(text)
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{source}: not valid YAML: {exc}") from None
    path = ""
    if name is not None:
        root = _select_child(root, name, source)
        path = name
    if root is None:
        raise ScenarioError(f"{source}: the scenario is empty")
    check_yaml_against_schema(root, Scenario, source=source, path=path)
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text, child_name=name) if name else yaml_load_typed(
            schema=Scenario, data=text
        )
    except Exception as exc:  # Drake raises RuntimeError/ValueError/KeyError
        raise ScenarioError(f"{source}{' (' + name + ')' if name else ''}: {exc}") from None
    validate_scenario(scenario, where=f"{source}{' (' + name + ')' if name else ''}")
    return scenario


def _select_child(root, name: str, source: str):
    if not isinstance(root, yaml.MappingNode):
        raise ScenarioError(f"{source}: scenario '{name}' requested but the file is not a mapping of names")
    names = [k.value for k, _ in root.value]
    for k, v in root.value:
        if k.value == name:
            return v
    raise ScenarioError(f"{source}: no scenario named '{name}' (available: {', '.join(names)})")


def validate_scenario(scenario: Scenario, *, where: str = "scenario") -> None:
    """Check the values of a loaded scenario; raise ScenarioError naming the field."""

    def fail(field_path: str, value, why: str):
        raise ScenarioError(f"{where}: {field_path} = {value!r}: {why}")

    if not scenario.robot:
        fail("robot", scenario.robot, "must name the arm's model instance")
    if len(scenario.initial_position) != 6:
        fail("initial_position", scenario.initial_position, "needs 6 joint positions (rad)")
    if not 0.0 <= scenario.initial_gripper_opening <= 0.16:
        fail("initial_gripper_opening", scenario.initial_gripper_opening, "must be in [0, 0.16] m")
    if len(scenario.workpiece_offset) != 3:
        fail("workpiece_offset", scenario.workpiece_offset, "needs 3 coordinates (m)")
    if not scenario.plant_time_step > 0.0:
        fail("plant_time_step", scenario.plant_time_step, "must be > 0 s")
    names: set[str] = set()
    for i, s in enumerate(scenario.superquadrics):
        f = f"superquadrics[{i}]" + (f" ('{s.name}')" if s.name else "")
        if not s.name or s.name in names:
            fail(f + ".name", s.name, "must be a non-empty name unique among the superquadrics")
        names.add(s.name)
        if s.role not in SUPERQUADRIC_ROLES:
            fail(f + ".role", s.role, f"unknown role; expected one of {', '.join(SUPERQUADRIC_ROLES)}")
        if s.frame not in SUPERQUADRIC_FRAMES:
            fail(f + ".frame", s.frame, f"unknown frame; expected one of {', '.join(SUPERQUADRIC_FRAMES)}")
        for axis in ("a", "b", "c", "eps1", "eps2"):
            if not getattr(s, axis) > 0.0:
                fail(f"{f}.{axis}", getattr(s, axis), "must be > 0")
        for j, skill in enumerate(s.skills):
            if skill not in SKILL_ROLES:
                fail(f"{f}.skills[{j}]", skill, f"unknown skill; expected one of {', '.join(SKILL_ROLES)}")
        _check_pose(fail, f, s.position, s.quaternion)
    names = set()
    for i, o in enumerate(scenario.dynamic_objects):
        f = f"dynamic_objects[{i}]" + (f" ('{o.name}')" if o.name else "")
        if not o.name or o.name in names:
            fail(f + ".name", o.name, "must be a non-empty name unique among the dynamic objects")
        names.add(o.name)
        if o.shape not in DYNAMIC_SHAPES:
            fail(f + ".shape", o.shape, f"unknown shape; expected one of {', '.join(DYNAMIC_SHAPES)}")
        if len(o.size) != DYNAMIC_SHAPES[o.shape] or not all(x > 0.0 for x in o.size):
            fail(f + ".size", o.size, f"a {o.shape} needs {DYNAMIC_SHAPES[o.shape]} positive lengths (m)")
        _check_pose(fail, f, o.position, o.quaternion)
    if scenario.task_space is not None and scenario.task_spaces:
        fail("task_spaces", f"{len(scenario.task_spaces)} entries",
             "give either task_space (one direction) or task_spaces (several), not both")
    if scenario.task_space is not None:
        _check_task_space(fail, "task_space", scenario.task_space)
    names = set()
    for i, ts in enumerate(scenario.task_spaces):
        f = f"task_spaces[{i}]" + (f" ('{ts.name}')" if ts.name else "")
        if not ts.name or ts.name in names:
            fail(f + ".name", ts.name, "must be a non-empty name unique among the task spaces")
        names.add(ts.name)
        _check_task_space(fail, f, ts)
        first = scenario.task_spaces[0]
        if ts.frame != first.frame:
            fail(f + ".frame", ts.frame,
                 f"must equal task_spaces[0].frame '{first.frame}' (one device, one tool frame)")
        if abs(ts.step - first.step) > 1e-12:
            fail(f + ".step", ts.step, f"must equal task_spaces[0].step {first.step} m (one voxel grid in the view)")


def _check_task_space(fail, f: str, ts) -> None:
    if len(ts.lower) != 3 or len(ts.upper) != 3:
        fail(f"{f}.lower/upper", (ts.lower, ts.upper), "need 3 coordinates each (m)")
    if any(lo > hi for lo, hi in zip(ts.lower, ts.upper)):
        fail(f"{f}.lower", ts.lower, f"must not exceed {f}.upper {ts.upper}")
    if not ts.step > 0.0:
        fail(f"{f}.step", ts.step, "must be > 0 m")
    if ts.frame not in TOOL_FRAMES:
        fail(f"{f}.frame", ts.frame, f"unknown frame; expected one of {', '.join(TOOL_FRAMES)}")
    if not ts.orientations:
        fail(f"{f}.orientations", ts.orientations, "needs at least one quaternion")
    for j, q in enumerate(ts.orientations):
        if len(q) != 4 or np.linalg.norm(q) < 1e-9:
            fail(f"{f}.orientations[{j}]", q, "must be a non-zero quaternion (w, x, y, z)")
    if ts.direction and (len(ts.direction) != 3 or not np.linalg.norm(ts.direction) > 1e-9):
        fail(f"{f}.direction", ts.direction, "must be a non-zero 3-vector (the nominal tool z axis in W)")


def task_spaces_of(scenario: Scenario) -> list:
    """The scenario's task spaces: ``[task_space]`` (one direction), ``task_spaces`` or [] (none)."""
    if scenario.task_space is not None:
        return [scenario.task_space]
    return list(scenario.task_spaces)


def primary_task_space(scenario: Scenario):
    """The first task space (its ``step`` and ``frame`` hold for all), or None."""
    spaces = task_spaces_of(scenario)
    return spaces[0] if spaces else None


def nominal_direction(ts) -> np.ndarray:
    """Unit nominal tool z axis (W) of a task space: its ``direction``, else its first orientation's z axis."""
    if ts.direction:
        d = np.asarray(ts.direction, dtype=float)
        return d / np.linalg.norm(d)
    from lfdia_drake.common.rotations import z_axis

    return z_axis(ts.quaternions()[0])


def _check_pose(fail, f: str, position, quaternion) -> None:
    if len(position) != 3:
        fail(f + ".position", position, "needs 3 coordinates (m)")
    if len(quaternion) != 4 or np.linalg.norm(quaternion) < 1e-9:
        fail(f + ".quaternion", quaternion, "must be a non-zero quaternion (w, x, y, z)")


@dataclasses.dataclass(frozen=True)
class ScenarioInstances:
    """Model instances a scenario added to a plant (``gripper`` may be None)."""

    robot: typing.Any
    gripper: typing.Any


def add_scenario_models(scenario: Scenario, plant, parser) -> ScenarioInstances:
    """Process the scenario's directives into an un-finalised plant.

    Registers the ``lfdia_drake_models`` package on ``parser``, adds every
    directive and checks that the named robot and gripper instances exist.
    Default joint positions are set by :func:`set_default_state` after
    ``Finalize``.
    """
    from pydrake.multibody.parsing import ProcessModelDirectives

    from lfdia_drake.models import add_package

    add_package(parser)
    where = f"scenario '{scenario.name or '<unnamed>'}'"
    from pydrake.multibody.parsing import ModelDirectives

    try:
        ProcessModelDirectives(ModelDirectives(directives=scenario.directives), plant, parser)
    except RuntimeError as exc:
        raise ScenarioError(f"{where}: directives: {exc}") from None

    def instance(field_name: str, value: str):
        if not plant.HasModelInstanceNamed(value):
            have = [plant.GetModelInstanceName(plant.GetModelInstanceByName(n)) for n in _instance_names(plant)]
            raise ScenarioError(
                f"{where}: {field_name} = '{value}' is not a model instance added by the directives "
                f"(instances: {', '.join(have)})"
            )
        return plant.GetModelInstanceByName(value)

    robot = instance("robot", scenario.robot)
    gripper = instance("gripper", scenario.gripper) if scenario.gripper else None
    return ScenarioInstances(robot=robot, gripper=gripper)


def _instance_names(plant) -> list[str]:
    from pydrake.multibody.tree import ModelInstanceIndex

    return [plant.GetModelInstanceName(ModelInstanceIndex(i)) for i in range(2, plant.num_model_instances())]


def set_default_state(scenario: Scenario, plant, instances: ScenarioInstances) -> None:
    """Set the finalised plant's default arm positions and gripper opening."""
    q0 = np.asarray(scenario.initial_position, dtype=float)
    if plant.num_positions(instances.robot) != 6:
        raise ScenarioError(
            f"scenario '{scenario.name}': robot '{scenario.robot}' has "
            f"{plant.num_positions(instances.robot)} positions, expected 6"
        )
    lo = plant.GetPositionLowerLimits()
    hi = plant.GetPositionUpperLimits()
    full = plant.GetDefaultPositions()
    plant.SetPositionsInArray(instances.robot, q0, full)
    if instances.gripper is not None and plant.num_positions(instances.gripper) == 2:
        plant.SetPositionsInArray(instances.gripper, np.full(2, 0.5 * scenario.initial_gripper_opening), full)
    bad = np.flatnonzero((full < lo - 1e-12) | (full > hi + 1e-12))
    if bad.size:
        raise ScenarioError(
            f"scenario '{scenario.name}': initial_position {scenario.initial_position} is outside the joint limits"
        )
    plant.SetDefaultPositions(full)
