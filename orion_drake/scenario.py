"""Scenario: a typed description of a station (plant, models, controller, cameras),
loaded from YAML with Drake's ``yaml_load_typed``.

A task's scenario file in ``diagrams/`` extends the shared station,
``diagrams/station_base.yaml`` (plant config, the table and the Panda welded on
it, the Panda's gains, the camera, visualization), and holds only its own::

    base: station_base.yaml
    directives:
    - add_model: {name: mug, file: package://orion_drake_models/mug/mug.sdf}
    - add_model: {name: coaster, file: package://orion_drake_models/coaster/coaster.sdf}
    objects: [mug, coaster]

``base:`` (a path relative to the file, else a name in ``diagrams/``; it may
itself have a base) is loaded first; the file's ``directives`` are appended to
the base's, and every other key it gives overrides the base's (mappings such
as ``cameras`` key by key, a nested struct field by field). A file without
``base:`` is a whole scenario.

Unknown keys and missing model or base files are reported as a
``ScenarioError`` that names the key or file.
"""


import dataclasses as dc
import math
import re
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import ModelDirective, PackageMap
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.sensors import CameraConfig
from pydrake.visualization import VisualizationConfig

from orion_drake.errors import ScenarioError
from orion_drake.resources import MODELS_PACKAGE, add_models_package, scenario_path
from orion_drake.sensors import SensorModelConfig

#: The ORION authors' joint impedance gains (deoxys), N m/rad and N m s/rad.
ORION_KP = [100.0, 100.0, 100.0, 100.0, 75.0, 150.0, 50.0]
ORION_KD = [20.0, 20.0, 20.0, 20.0, 7.5, 15.0, 5.0]
#: A home configuration (rad) that keeps the arm clear of the workspace view.
PANDA_HOME = [0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398]


@dc.dataclass
class HandConfig:
    """Position control of the Franka hand's two fingers."""

    kp: float = 2000.0
    """Finger position gain, N/m."""
    kd: float = 40.0
    """Finger velocity gain, N s/m."""
    force_limit: float = 40.0
    """Largest force of one finger, N (the grip force when closed on an object)."""


@dc.dataclass
class PandaConfig:
    """Joint impedance control of the arm (gravity compensated) and the hand."""

    model: str = "panda"
    """Name of the Panda's model instance in the directives."""
    kp: list[float] = dc.field(default_factory=lambda: list(ORION_KP))
    """Joint stiffness, N m/rad, joints 1..7."""
    kd: list[float] = dc.field(default_factory=lambda: list(ORION_KD))
    """Joint damping, N m s/rad, joints 1..7."""
    q_home: list[float] = dc.field(default_factory=lambda: list(PANDA_HOME))
    """Initial and home joint positions, rad."""
    hand: HandConfig = dc.field(default_factory=HandConfig)


@dc.dataclass
class Pose:
    """A rigid pose held exactly: translation (m) and rotation matrix rows.

    (Drake's ``schema.Transform`` stores a rotation as roll-pitch-yaw degrees,
    which does not give back a computed rotation bit for bit.)"""

    translation: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 0.0])
    """m."""
    rotation: list[list[float]] = dc.field(
        default_factory=lambda: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    """3x3 rotation matrix, row by row."""

    @staticmethod
    def of(X: RigidTransform) -> "Pose":
        return Pose([float(v) for v in X.translation()],
                    [[float(v) for v in row] for row in X.rotation().matrix()])

    def rigid_transform(self) -> RigidTransform:
        return RigidTransform(RotationMatrix(np.array(self.rotation, float)),
                              np.array(self.translation, float))


@dc.dataclass
class ShapeConfig:
    """One primitive of a ``BodyConfig``, in the body frame B."""

    kind: str = "box"
    """``box`` (size: x, y, z) or ``cylinder`` (size: radius, length along z_S)."""
    size: list[float] = dc.field(default_factory=list)
    """m."""
    X_BS: Pose = dc.field(default_factory=Pose)
    rgba: list[float] = dc.field(default_factory=lambda: [0.5, 0.5, 0.5, 1.0])
    visual: bool = True
    """Drawn and rendered by the cameras."""
    friction: float | None = None
    """Coulomb friction of its collision geometry (None: no collision geometry)."""
    hydroelastic_modulus: float | None = None
    """Pa: compliant hydroelastic contact (None: point contact)."""


@dc.dataclass
class BodyConfig:
    """A body made of primitives, added to the plant after the directives:
    a free rigid body in its own model instance ``name``, or with ``mass`` 0
    geometry on the world body (e.g. a table cover)."""

    name: str = ""
    shapes: list[ShapeConfig] = dc.field(default_factory=list)
    mass: float = 0.0
    """kg (0: fixed to the world)."""
    p_BoBcm: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 0.0])
    """Centre of mass in B, m."""
    unit_inertia: list[float] = dc.field(default_factory=list)
    """Unit inertia about Bo, m^2: [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] (empty: that
    of the first shape as a uniform solid, ``p_BoBcm`` then its centre)."""


@dc.dataclass
class CalibrationConfig:
    """How far what the robot is told of itself is off from the truth (a
    calibration error; zero by default)."""

    camera_pose_errors: dict[str, Pose] = dc.field(default_factory=dict)
    """Camera key -> X_CE: the camera's reported pose ``<camera>.X_WC`` is
    X_WC X_CE, with X_WC its true pose (``<camera>.X_WC_true``)."""
    joint_offsets: list[float] = dc.field(default_factory=list)
    """Encoder offsets of joints 1..7, rad (empty: none): the arm's measured
    position is q + offset, and the impedance controller servos that."""


@dc.dataclass
class ObjectPhysics:
    """One free object's physical parameters, changed from its model's."""

    mass_scale: float = 1.0
    """Its mass times this (the inertia scales with it)."""
    friction: float | None = None
    """Coulomb friction (static = dynamic) of all its collision geometry (None: the model's)."""
    com_offset: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 0.0])
    """Its centre of mass moved by this in its body frame, m."""


@dc.dataclass
class Scenario:
    """Everything needed to build a station diagram."""

    plant_config: MultibodyPlantConfig = dc.field(
        default_factory=lambda: MultibodyPlantConfig(
            time_step=0.002, discrete_contact_approximation="sap"
        )
    )
    directives: list[ModelDirective] = dc.field(default_factory=list)
    panda: PandaConfig = dc.field(default_factory=PandaConfig)
    cameras: dict[str, CameraConfig] = dc.field(default_factory=dict)
    visualization: VisualizationConfig = dc.field(default_factory=VisualizationConfig)
    objects: list[str] = dc.field(default_factory=list)
    """Model instances of free task objects (their poses are set per episode)."""
    bodies: list[BodyConfig] = dc.field(default_factory=list)
    """Bodies of primitives added after the directives (a trial's distractors,
    table cover, another instance of a task object)."""
    camera_poses: dict[str, Pose] = dc.field(default_factory=dict)
    """Camera key -> the pose X_WC of its colour frame, which then replaces
    what its ``X_PB`` says (an exact pose, e.g. a trial's camera)."""
    sensor_models: dict[str, SensorModelConfig] = dc.field(default_factory=dict)
    """Camera key -> its measurement errors (``orion_drake.sensors``); a
    camera without one outputs the ideal images."""
    calibration: CalibrationConfig = dc.field(default_factory=CalibrationConfig)
    physics: dict[str, ObjectPhysics] = dc.field(default_factory=dict)
    """Free object (model instance) name -> its changed physical parameters."""


def load_scenario(path_or_name: str | Path) -> Scenario:
    """Loads and checks a scenario file (a path, or a name in ``diagrams/``)."""
    path = scenario_path(path_or_name)
    scenario = _load_file(path, seen=())
    check_scenario(scenario, source=str(path))
    return scenario


_BASE_KEY = re.compile(r"^base:[ \t]*(\S+)[ \t]*(#.*)?$", re.MULTILINE)
"""A top-level ``base: FILE`` line of a scenario file."""


def _load_file(path: Path, seen: tuple[Path, ...]) -> Scenario:
    """The scenario of ``path``, merged onto its base's (recursively)."""
    if not path.is_file():
        raise ScenarioError(f"scenario file not found: {path}")
    if path.resolve() in seen:
        raise ScenarioError(f"{path}: base: the scenario extends itself")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as e:
        raise ScenarioError(f"{path}: not UTF-8 text (byte {e.start})") from None
    bases = _BASE_KEY.findall(text)
    if len(bases) > 1:
        raise ScenarioError(f"{path}: base: given {len(bases)} times")
    if not bases:
        return _load_typed(path, text, Scenario())
    base_path = path.parent / bases[0][0]
    if not base_path.is_file():
        base_path = scenario_path(bases[0][0])
    if not base_path.is_file():
        raise ScenarioError(f"{path}: base: scenario file not found: {base_path}")
    base = _load_file(base_path, seen + (path.resolve(),))
    own = _load_typed(path, _BASE_KEY.sub("", text), dc.replace(base, directives=[]))
    own.directives = base.directives + own.directives
    return own


def _load_typed(path: Path, text: str, defaults: Scenario) -> Scenario:
    """``text`` (the file ``path``) read onto ``defaults``."""
    try:
        return yaml_load_typed(schema=Scenario, data=text, defaults=defaults,
                               retain_map_defaults=True)
    except Exception as e:  # yaml_load_typed raises RuntimeError / KeyError etc.
        message = " ".join(str(e).split())
        raise ScenarioError(f"{path}: {message}") from None


def check_scenario(scenario: Scenario, source: str = "scenario") -> None:
    """Checks what yaml_load_typed does not: model files exist, names are known."""
    package_map = PackageMap()
    add_models_package(package_map)
    names = set()
    for i, directive in enumerate(scenario.directives):
        if directive.add_directives is not None:
            resolve_model_uri(package_map, directive.add_directives.file, source, i)
        if directive.add_model is None:
            continue
        add_model = directive.add_model
        names.add(add_model.name)
        file = resolve_model_uri(package_map, add_model.file, source, i)
        if not Path(file).is_file():
            raise ScenarioError(
                f"{source}: directives[{i}].add_model.file: model file not found: "
                f"{add_model.file} (resolved to {file})"
            )
    names |= _check_bodies(scenario, source)
    if scenario.panda.model not in names:
        raise ScenarioError(
            f"{source}: panda.model: no model instance named "
            f"'{scenario.panda.model}' among the directives ({sorted(names)})"
        )
    for obj in scenario.objects:
        if obj not in names:
            raise ScenarioError(
                f"{source}: objects: no model instance named '{obj}' among the "
                f"directives and bodies ({sorted(names)})"
            )
    for field_name, values in (("kp", scenario.panda.kp), ("kd", scenario.panda.kd),
                               ("q_home", scenario.panda.q_home)):
        if len(values) != 7:
            raise ScenarioError(
                f"{source}: panda.{field_name}: expected 7 values, got {len(values)}"
            )
    for name, camera in scenario.cameras.items():
        try:
            camera.MakeCameras()  # Validates sizes, focal lengths and clipping.
        except Exception as e:
            raise ScenarioError(f"{source}: cameras.{name}: {e}") from None
        if not 0 < camera.fps < 1e4:
            raise ScenarioError(f"{source}: cameras.{name}.fps: must be in (0, 1e4) Hz, got {camera.fps}")
    _check_lab_fields(scenario, source)
    _check_numbers(scenario, source)


def _check_lab_fields(scenario: Scenario, source: str) -> None:
    """The sensor models, calibration errors and physics name known cameras
    and objects and hold values in range."""
    for field_name, keys in (("sensor_models", scenario.sensor_models),
                             ("calibration.camera_pose_errors",
                              scenario.calibration.camera_pose_errors)):
        for key in keys:
            if key not in scenario.cameras:
                raise ScenarioError(f"{source}: {field_name}.{key}: no camera '{key}' "
                                    f"(cameras: {sorted(scenario.cameras)})")
    offsets = scenario.calibration.joint_offsets
    if offsets and len(offsets) != 7:
        raise ScenarioError(f"{source}: calibration.joint_offsets: expected 7 values (rad) "
                            f"or none, got {len(offsets)}")
    for name, physics in scenario.physics.items():
        where = f"{source}: physics.{name}"
        if name not in scenario.objects:
            raise ScenarioError(f"{where}: not a free object of the scenario "
                                f"(objects: {scenario.objects})")
        if not physics.mass_scale > 0:
            raise ScenarioError(f"{where}.mass_scale: must be > 0, got {physics.mass_scale}")
        if physics.friction is not None and not physics.friction > 0:
            raise ScenarioError(f"{where}.friction: must be > 0, got {physics.friction}")
        if len(physics.com_offset) != 3:
            raise ScenarioError(f"{where}.com_offset: expected 3 values (m), "
                                f"got {len(physics.com_offset)}")
    for key, model in scenario.sensor_models.items():
        depth = model.depth
        if depth is not None and (depth.subpixel < 0 or depth.baseline_m <= 0
                                  or depth.focal_px <= 0 or len(depth.shift_px) != 2):
            raise ScenarioError(f"{source}: sensor_models.{key}.depth: subpixel must be >= 0, "
                                f"baseline_m and focal_px > 0, shift_px two values (px)")
        if model.colour is not None and len(model.colour.gain) != 3:
            raise ScenarioError(f"{source}: sensor_models.{key}.colour.gain: expected 3 "
                                f"values (r, g, b), got {len(model.colour.gain)}")


class _UntaggedLoader(yaml.SafeLoader):
    """Reads Drake's tagged YAML (``!Rpy {...}``) as plain mappings and lists."""


def _untagged(loader, suffix, node):
    if isinstance(node, yaml.MappingNode):
        return loader.construct_mapping(node, deep=True)
    if isinstance(node, yaml.SequenceNode):
        return loader.construct_sequence(node, deep=True)
    return loader.construct_scalar(node)


_UntaggedLoader.add_multi_constructor("!", _untagged)


def _check_numbers(scenario: Scenario, source: str) -> None:
    """Every number of the scenario finite; the step and gains positive."""
    def walk(value, where):
        if isinstance(value, float) and not math.isfinite(value):
            raise ScenarioError(f"{source}: {where}: must be a finite number, got {value}")
        items = value.items() if isinstance(value, dict) else \
            enumerate(value) if isinstance(value, list) else ()
        for key, v in items:
            walk(v, f"{where}[{key}]" if isinstance(key, int) else f"{where}.{key}" if where else key)

    walk(yaml.load(yaml_dump_typed(scenario), Loader=_UntaggedLoader), "")
    if not scenario.plant_config.time_step > 0:
        raise ScenarioError(f"{source}: plant_config.time_step: must be > 0 s "
                            f"(a discrete plant), got {scenario.plant_config.time_step}")
    p = scenario.panda
    for where, values in (("panda.kp", p.kp), ("panda.kd", p.kd),
                          ("panda.hand", [p.hand.kp, p.hand.kd, p.hand.force_limit])):
        if min(values) < 0:
            raise ScenarioError(f"{source}: {where}: gains and limits must be >= 0, got {values}")


def _check_bodies(scenario: Scenario, source: str) -> set[str]:
    """Checks the bodies' shapes and names and every pose's rotation; the bodies' names."""
    from orion_drake.bodies import drake_shape
    poses = [(f"camera_poses.{key}", pose) for key, pose in scenario.camera_poses.items()]
    for key in scenario.camera_poses:
        if key not in scenario.cameras:
            raise ScenarioError(f"{source}: camera_poses.{key}: no such camera "
                                f"(cameras: {sorted(scenario.cameras)})")
    names = set()
    for i, body in enumerate(scenario.bodies):
        if body.name in names:
            raise ScenarioError(f"{source}: bodies[{i}].name: '{body.name}' given twice")
        names.add(body.name)
        for k, shape in enumerate(body.shapes):
            drake_shape(shape, f"{source}: bodies[{i}].shapes[{k}]")
        poses += [(f"bodies[{i}].shapes[{k}].X_BS", s.X_BS) for k, s in enumerate(body.shapes)]
    for where, pose in poses:
        R = np.asarray(pose.rotation, float)
        if len(pose.translation) != 3 or not np.all(np.isfinite(pose.translation)) or \
                R.shape != (3, 3) or not np.all(np.isfinite(R)) or \
                not np.allclose(R @ R.T, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
            raise ScenarioError(f"{source}: {where}: a pose takes a translation of 3 "
                                f"values and a 3x3 rotation matrix")
    return names


def resolve_model_uri(package_map: PackageMap, uri: str, source: str, index: int) -> str:
    """A ``package://`` URI of the project's models package as a file path
    inside that package.

    Model files are confined to the registered package: a ``file://`` URI, a
    plain path, or a ``package://`` path that leaves the package (``..``) is
    refused, and so is any other package (``package://drake_models`` would
    download at run time, which this project never does).
    """
    where = f"{source}: directives[{index}].add_model.file"
    if not uri.startswith("package://"):
        raise ScenarioError(f"{where}: {uri}: name model files by package:// URI "
                            f"(package://{MODELS_PACKAGE}/...); other paths are refused")
    package, _, rest = uri[len("package://"):].partition("/")
    if package != MODELS_PACKAGE:
        raise ScenarioError(f"{where}: unknown package '{package}' in {uri} (known: {MODELS_PACKAGE})")
    root = Path(package_map.GetPath(package)).resolve()
    path = (root / rest).resolve()
    if root not in path.parents:
        raise ScenarioError(f"{where}: {uri} leaves the package {MODELS_PACKAGE}")
    return str(path)
