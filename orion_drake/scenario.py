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
import re
from pathlib import Path

from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.parsing import ModelDirective, PackageMap
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.sensors import CameraConfig
from pydrake.visualization import VisualizationConfig

from orion_drake.errors import ScenarioError
from orion_drake.resources import MODELS_PACKAGE, add_models_package, scenario_path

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
    text = path.read_text()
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
    if scenario.panda.model not in names:
        raise ScenarioError(
            f"{source}: panda.model: no model instance named "
            f"'{scenario.panda.model}' among the directives ({sorted(names)})"
        )
    for obj in scenario.objects:
        if obj not in names:
            raise ScenarioError(
                f"{source}: objects: no model instance named '{obj}' among the "
                f"directives ({sorted(names)})"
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


def resolve_model_uri(package_map: PackageMap, uri: str, source: str, index: int) -> str:
    """A ``package://`` or ``file://`` URI (or plain path) as a file path.

    Only the project's own package is known: ``package://drake_models`` would
    download at run time, which this project never does.
    """
    if uri.startswith("package://"):
        package, _, rest = uri[len("package://"):].partition("/")
        if package != MODELS_PACKAGE:
            raise ScenarioError(
                f"{source}: directives[{index}].add_model.file: unknown package "
                f"'{package}' in {uri} (known: {MODELS_PACKAGE})"
            )
        return str(Path(package_map.GetPath(package)) / rest)
    if uri.startswith("file://"):
        return uri[len("file://"):]
    return uri
