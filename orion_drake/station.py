"""MakeStation: a simulated Franka Panda station as one Drake ``Diagram``.

The diagram holds a discrete ``MultibodyPlant`` + ``SceneGraph`` (VTK renderer),
the Panda on a table, the task objects, joint impedance control of the arm,
position control of the fingers, and RGB-D cameras. Its exported ports:

Inputs
  ``panda.desired_state``   [q_d (7), v_d (7)] of the arm, rad and rad/s.
  ``hand.position_command`` [w] commanded finger opening, m (0 = closed, 0.08 open).
Outputs
  ``panda.state_estimated`` [q (7), v (7)] of the arm.
  ``hand.state_measured``   [w, dw/dt] finger opening, m and m/s.
  ``<camera>.rgb_image``    ImageRgba8U, ``<camera>.depth_image`` ImageDepth32F (m),
  ``<camera>.label_image``  ImageLabel16I, ``<camera>.X_WC`` RigidTransform of the
                            colour camera frame C (+z forward, +x right, +y down)
                            as calibrated (off by ``calibration.camera_pose_errors``).
  ``<camera>.rgb_image_ideal``, ``<camera>.depth_image_ideal``, ``<camera>.X_WC_true``:
                            what the renderer drew and where the camera truly is;
                            with a ``sensor_models`` entry, ``rgb_image`` and
                            ``depth_image`` are measured (``RgbdSensorModel``),
                            else the ideal ones.
  ``plant_state``, ``body_poses``, ``contact_results``, ``query_object``:
                            simulator ground truth, for scoring and for the
                            ``scripted``/``oracle`` policies only.

Joint impedance control: tau = kp (q_d - q) + kd (v_d - v) + tau_g(q). The
stiffness and damping terms are the plant's PD-controlled actuators (integrated
implicitly by the SAP solver, so the authors' gains are stable at any step); the
gravity term tau_g is computed by ``GravityCompensation`` on a controller plant
that holds the Panda alone. Actuator efforts are clamped to the Panda's effort limits.

Calibration error (``scenario.calibration``): with joint offsets, the arm's
reported state is q + offset and the desired state is servoed there (the plant
receives q_d - offset), as a robot with miscalibrated encoders does. The
objects' changed physics (``scenario.physics``): friction is set on their
geometry when the station is built; mass and centre of mass are context
parameters, set by ``apply_physics`` on each new context.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    MakeRenderEngineVtk,
    Meshcat,
    MeshcatParams,
    ProximityProperties,
    RenderEngineVtkParams,
    RoleAssign,
)
from pydrake.lcm import DrakeLcm
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import (
    ModelDirectives,
    Parser,
    ProcessModelDirectives,
)
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    CoulombFriction,
    MultibodyPlant,
)
from pydrake.multibody.tree import JointActuatorIndex, PdControllerGains, SpatialInertia
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import (
    Adder,
    ConstantValueSource,
    ConstantVectorSource,
    MatrixGain,
    Multiplexer,
)
from pydrake.systems.sensors import RgbdSensor
from pydrake.visualization import ApplyVisualizationConfig

from orion_drake.bodies import add_bodies
from orion_drake.errors import ScenarioError
from orion_drake.resources import add_models_package
from orion_drake.scenario import Scenario
from orion_drake.systems.gravity_compensation import GravityCompensation
from orion_drake.systems.rgbd_sensor_model import RgbdSensorModel

ARM_JOINTS = [f"panda_joint{i}" for i in range(1, 8)]
FINGER_JOINTS = ["panda_finger_joint1", "panda_finger_joint2"]
TOOL_FRAME = "panda_tool"
HAND_BODY = "panda_hand"
FINGER_BODIES = ["panda_leftfinger", "panda_rightfinger"]
MAX_OPENING = 0.08


def StartMeshcat() -> Meshcat:
    """A Meshcat server bound to localhost only."""
    return Meshcat(MeshcatParams(host="localhost"))


def _add_models(scenario: Scenario, plant: MultibodyPlant) -> Parser:
    parser = Parser(plant)
    add_models_package(parser.package_map())
    try:
        ProcessModelDirectives(
            ModelDirectives(directives=scenario.directives), plant, parser
        )
    except Exception as e:
        raise ScenarioError("directives: " + " ".join(str(e).split())) from None
    return parser


def _panda_file(scenario: Scenario) -> str:
    for d in scenario.directives:
        if d.add_model is not None and d.add_model.name == scenario.panda.model:
            return d.add_model.file
    raise ScenarioError(f"panda.model: no add_model named {scenario.panda.model}")


def _state_selectors(plant: MultibodyPlant, panda) -> tuple[np.ndarray, np.ndarray]:
    """Rows that map the Panda instance state [q(9), v(9)] to the arm state
    [q(7), v(7)] and to the hand state [w, dw/dt]."""
    starts = sorted(
        plant.get_joint(j).position_start() for j in plant.GetJointIndices(panda)
        if plant.get_joint(j).num_positions() > 0
    )
    first_q = starts[0]
    nq = plant.num_positions(panda)
    nv = plant.num_velocities(panda)
    vstarts = sorted(
        plant.get_joint(j).velocity_start() for j in plant.GetJointIndices(panda)
        if plant.get_joint(j).num_velocities() > 0
    )
    first_v = vstarts[0]
    arm = np.zeros((14, nq + nv))
    for i, name in enumerate(ARM_JOINTS):
        joint = plant.GetJointByName(name, panda)
        arm[i, joint.position_start() - first_q] = 1.0
        arm[7 + i, nq + joint.velocity_start() - first_v] = 1.0
    hand = np.zeros((2, nq + nv))
    for name in FINGER_JOINTS:
        joint = plant.GetJointByName(name, panda)
        hand[0, joint.position_start() - first_q] = 1.0
        hand[1, nq + joint.velocity_start() - first_v] = 1.0
    return arm, hand


def _desired_state_gain(plant: MultibodyPlant, panda) -> np.ndarray:
    """Maps [q_d arm (7), v_d arm (7), w] to the plant's PD desired state of the
    Panda instance, [q_d, v_d] over its actuators in actuator order."""
    actuators = [plant.get_joint_actuator(a) for a in plant.GetJointActuatorIndices(panda)]
    n = len(actuators)
    gain = np.zeros((2 * n, 15))
    for row, actuator in enumerate(actuators):
        name = actuator.joint().name()
        if name in ARM_JOINTS:
            i = ARM_JOINTS.index(name)
            gain[row, i] = 1.0
            gain[n + row, 7 + i] = 1.0
        elif name in FINGER_JOINTS:
            gain[row, 14] = 0.5  # Each finger opens by half the width.
        else:
            raise ScenarioError(f"panda: unexpected actuated joint '{name}'")
    return gain


def MakeStation(scenario: Scenario, meshcat: Meshcat | None = None) -> Diagram:
    """Builds the station diagram described by ``scenario``.

    ``meshcat``: when given, the plant is drawn there (localhost only; see
    ``StartMeshcat``) and a rollout can be recorded with ``meshcat.StartRecording``.
    A trial's variation is an edit of the scenario (``variation.apply_variation``).
    """
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(scenario.plant_config, builder)
    plant.set_name("plant")
    panda = _add_station_models(scenario, plant, scene_graph)
    _add_gravity_compensation(builder, scenario, plant, panda)
    offsets = np.asarray(scenario.calibration.joint_offsets or np.zeros(7), float)
    _add_panda_command(builder, plant, panda, offsets)
    arm_state = _add_panda_state(builder, plant, panda, offsets)
    _add_cameras(builder, scene_graph, scenario, _robot_labels(plant, panda), arm_state)
    _export_ground_truth(builder, plant, scene_graph)
    if meshcat is not None:
        ApplyVisualizationConfig(
            scenario.visualization, builder, plant=plant, scene_graph=scene_graph,
            meshcat=meshcat, lcm=DrakeLcm("memq://null"),
        )
    diagram = builder.Build()
    diagram.set_name("station")
    return diagram


def _add_station_models(scenario: Scenario, plant: MultibodyPlant, scene_graph):
    """Adds the scenario's models (directives, then bodies) to ``plant``, sets
    the objects' friction and the Panda's gains and home positions, and
    finalises it; the Panda's instance."""
    _add_models(scenario, plant)
    add_bodies(plant, scenario.bodies)
    _set_friction(scenario, plant, scene_graph)
    panda = plant.GetModelInstanceByName(scenario.panda.model)
    _set_panda_gains(plant, panda, scenario.panda)
    plant.Finalize()
    q_home = np.concatenate([scenario.panda.q_home, [MAX_OPENING / 2, MAX_OPENING / 2]])
    for name, q in zip(ARM_JOINTS + FINGER_JOINTS, q_home):
        plant.GetJointByName(name, panda).set_default_positions([q])
    return panda


def _set_friction(scenario: Scenario, plant: MultibodyPlant, scene_graph) -> None:
    """Each ``physics`` entry's friction on all its object's collision geometry."""
    inspector = scene_graph.model_inspector()
    for name, physics in scenario.physics.items():
        if physics.friction is None:
            continue
        mu = CoulombFriction(physics.friction, physics.friction)
        for body_index in plant.GetBodyIndices(plant.GetModelInstanceByName(name)):
            for geometry in plant.GetCollisionGeometriesForBody(plant.get_body(body_index)):
                props = ProximityProperties(inspector.GetProximityProperties(geometry))
                props.UpdateProperty("material", "coulomb_friction", mu)
                scene_graph.AssignRole(plant.get_source_id(), geometry, props,
                                       RoleAssign.kReplace)


def apply_physics(station: Diagram, context, scenario: Scenario) -> None:
    """Sets the ``physics`` entries' masses and centres of mass in ``context``
    (the root context of a diagram holding the station, or the station's own
    when it is the root): the plant holds them as context parameters, so each
    new context needs this."""
    plant = station_plant(station)
    plant_context = plant.GetMyMutableContextFromRoot(context)
    for name, physics in scenario.physics.items():
        for body_index in plant.GetBodyIndices(plant.GetModelInstanceByName(name)):
            body = plant.get_body(body_index)
            M = body.default_spatial_inertia()
            if not np.isfinite(M.get_mass()) or M.get_mass() <= 0:
                continue
            p_BoBcm_old = M.get_com()
            G_BBcm = M.get_unit_inertia().ShiftToCenterOfMass(p_BoBcm_old)
            p_BoBcm = p_BoBcm_old + np.asarray(physics.com_offset, float)
            body.SetSpatialInertiaInBodyFrame(plant_context, SpatialInertia(
                M.get_mass() * physics.mass_scale, p_BoBcm,
                G_BBcm.ShiftFromCenterOfMass(-p_BoBcm)))


def _set_panda_gains(plant: MultibodyPlant, panda, cfg) -> None:
    """The arm's PD gains (kp, kd per joint) and the fingers' gains and force
    limit, on the plant's actuators (before Finalize)."""
    # (GetJointActuatorIndices is empty before Finalize; walk all actuators.)
    for i in range(plant.num_actuators()):
        actuator = plant.get_mutable_joint_actuator(JointActuatorIndex(i))
        if actuator.model_instance() != panda:
            continue
        name = actuator.joint().name()
        if name in ARM_JOINTS:
            i = ARM_JOINTS.index(name)
            actuator.set_controller_gains(PdControllerGains(p=cfg.kp[i], d=cfg.kd[i]))
        elif name in FINGER_JOINTS:
            actuator.set_controller_gains(PdControllerGains(p=cfg.hand.kp, d=cfg.hand.kd))
            actuator.set_effort_limit(cfg.hand.force_limit)


def _add_gravity_compensation(builder: DiagramBuilder, scenario: Scenario,
                              plant: MultibodyPlant, panda) -> None:
    """tau_g(q) of the Panda into its actuation input, from a controller plant
    that holds the Panda alone, welded where the station's Panda base is."""
    controller_plant = MultibodyPlant(time_step=scenario.plant_config.time_step)
    controller_parser = Parser(controller_plant)
    add_models_package(controller_parser.package_map())
    (controller_panda,) = controller_parser.AddModels(url=_panda_file(scenario))
    default_context = plant.CreateDefaultContext()
    base = plant.GetBodyByName("panda_link0", panda)
    controller_plant.WeldFrames(
        controller_plant.world_frame(),
        controller_plant.GetBodyByName("panda_link0", controller_panda).body_frame(),
        plant.EvalBodyPoseInWorld(default_context, base),
    )
    controller_plant.Finalize()
    controller_plant.set_name("controller_plant")
    gravity = builder.AddNamedSystem("gravity_compensation", GravityCompensation(controller_plant))
    builder.Connect(plant.get_state_output_port(panda), gravity.get_input_port(0))
    builder.Connect(gravity.get_output_port(0), plant.get_actuation_input_port(panda))


def _add_panda_command(builder: DiagramBuilder, plant: MultibodyPlant, panda,
                       offsets: np.ndarray) -> None:
    """The exported inputs ``panda.desired_state`` and ``hand.position_command``,
    mapped to the plant's PD desired state of the Panda (less the encoder
    ``offsets``, rad, when any is not zero)."""
    command_mux = builder.AddNamedSystem("panda_command_mux", Multiplexer([14, 1]))
    command_gain = builder.AddNamedSystem(
        "panda_command_gain", MatrixGain(_desired_state_gain(plant, panda))
    )
    builder.Connect(command_mux.get_output_port(), command_gain.get_input_port())
    builder.ExportInput(command_mux.get_input_port(1), "hand.position_command")
    if not np.any(offsets):
        builder.Connect(command_gain.get_output_port(), plant.get_desired_state_input_port(panda))
        builder.ExportInput(command_mux.get_input_port(0), "panda.desired_state")
        return
    desired = _add_offset(builder, "panda_desired_offset", -offsets)
    builder.Connect(desired.get_output_port(), command_mux.get_input_port(0))
    builder.Connect(command_gain.get_output_port(), plant.get_desired_state_input_port(panda))
    builder.ExportInput(desired.get_input_port(0), "panda.desired_state")


def _add_offset(builder: DiagramBuilder, name: str, offsets: np.ndarray):
    """An ``Adder`` that adds ``offsets`` (7, rad) to the positions of an arm
    state [q (7), v (7)] fed to its input 0."""
    adder = builder.AddNamedSystem(name, Adder(2, 14))
    constant = builder.AddNamedSystem(f"{name}_value",
                                      ConstantVectorSource(np.concatenate([offsets, np.zeros(7)])))
    builder.Connect(constant.get_output_port(), adder.get_input_port(1))
    return adder


def _add_panda_state(builder: DiagramBuilder, plant: MultibodyPlant, panda,
                     offsets: np.ndarray):
    """The exported outputs ``panda.state_estimated`` (arm, plus the encoder
    ``offsets``, rad) and ``hand.state_measured`` (finger opening), selected
    from the Panda's state; the arm's true state (an output port)."""
    arm_rows, hand_rows = _state_selectors(plant, panda)
    arm_state = builder.AddNamedSystem("panda_state_selector", MatrixGain(arm_rows))
    hand_state = builder.AddNamedSystem("hand_state_selector", MatrixGain(hand_rows))
    builder.Connect(plant.get_state_output_port(panda), arm_state.get_input_port())
    builder.Connect(plant.get_state_output_port(panda), hand_state.get_input_port())
    if np.any(offsets):
        measured = _add_offset(builder, "panda_measured_offset", offsets)
        builder.Connect(arm_state.get_output_port(), measured.get_input_port(0))
        builder.ExportOutput(measured.get_output_port(), "panda.state_estimated")
    else:
        builder.ExportOutput(arm_state.get_output_port(), "panda.state_estimated")
    builder.ExportOutput(hand_state.get_output_port(), "hand.state_measured")
    return arm_state.get_output_port()


def _robot_labels(plant: MultibodyPlant, panda) -> list[int]:
    """The label image values of the Panda's bodies (each geometry is labelled
    with its body's index)."""
    return [int(i) for i in plant.GetBodyIndices(panda)]


def _add_cameras(builder: DiagramBuilder, scene_graph, scenario: Scenario,
                 robot_labels: list[int], arm_state) -> None:
    """Each scenario camera as an ``RgbdSensor`` (one VTK renderer per
    ``renderer_name``), at its ``camera_poses`` entry if it has one, with its
    sensor model and calibration error if it has them (``arm_state``: the
    arm's true [q, v], for motion blur)."""
    renderers = set()
    for key, camera in scenario.cameras.items():
        if camera.renderer_name not in renderers:
            scene_graph.AddRenderer(camera.renderer_name,
                                    MakeRenderEngineVtk(_renderer_params(camera)))
            renderers.add(camera.renderer_name)
        X_WB = _camera_body_pose(key, camera)
        if key in scenario.camera_poses:
            X_WC = scenario.camera_poses[key].rigid_transform()
            X_WB = X_WC @ camera.X_BC.GetDeterministicValue().inverse()
        error = scenario.calibration.camera_pose_errors.get(key)
        _add_camera(builder, scene_graph, camera, X_WB,
                    None if error is None else error.rigid_transform())
        if key in scenario.sensor_models:
            _add_sensor_model(builder, camera, scenario.sensor_models[key], robot_labels,
                              arm_state)
        else:
            sensor = builder.GetSubsystemByName(f"rgbd_sensor_{camera.name}")
            builder.ExportOutput(sensor.color_image_output_port(), f"{camera.name}.rgb_image")
            builder.ExportOutput(sensor.depth_image_32F_output_port(),
                                 f"{camera.name}.depth_image")


def _add_sensor_model(builder: DiagramBuilder, camera, config, robot_labels, arm_state) -> None:
    """The camera's ``RgbdSensorModel`` between its renderer and its exported
    ``rgb_image`` and ``depth_image``."""
    sensor = builder.GetSubsystemByName(f"rgbd_sensor_{camera.name}")
    color, _ = camera.MakeCameras()
    K = np.asarray(color.core().intrinsics().intrinsic_matrix())
    model = builder.AddNamedSystem(f"sensor_model_{camera.name}", RgbdSensorModel(
        config, K, camera.width, camera.height, robot_labels))
    builder.Connect(sensor.color_image_output_port(), model.GetInputPort("rgb_image_ideal"))
    builder.Connect(sensor.depth_image_32F_output_port(), model.GetInputPort("depth_image_ideal"))
    builder.Connect(sensor.label_image_output_port(), model.GetInputPort("label_image"))
    builder.Connect(arm_state, model.GetInputPort("panda.state"))
    builder.ExportOutput(model.GetOutputPort("rgb_image"), f"{camera.name}.rgb_image")
    builder.ExportOutput(model.GetOutputPort("depth_image"), f"{camera.name}.depth_image")


def _renderer_params(camera) -> RenderEngineVtkParams:
    """The VTK renderer of ``camera``: its ``renderer_class`` parameters when
    they are ``RenderEngineVtkParams`` (e.g. lights), its background colour."""
    params = RenderEngineVtkParams()
    if isinstance(camera.renderer_class, RenderEngineVtkParams):
        params.lights = list(camera.renderer_class.lights)
        params.cast_shadows = camera.renderer_class.cast_shadows
        params.shadow_map_size = camera.renderer_class.shadow_map_size
    elif camera.renderer_class not in ("", "RenderEngineVtk"):
        raise ScenarioError(f"cameras.{camera.name}.renderer_class: only RenderEngineVtk "
                            f"is supported, got {camera.renderer_class!r}")
    params.default_clear_color = [camera.background.r(), camera.background.g(),
                                  camera.background.b()]
    return params


def _camera_body_pose(key: str, camera) -> RigidTransform:
    """X_WB of the camera's body frame B (``X_PB`` in the world)."""
    if camera.X_PB.base_frame not in (None, "", "world"):
        raise ScenarioError(
            f"cameras.{key}.X_PB.base_frame: only 'world' is supported, got "
            f"'{camera.X_PB.base_frame}'"
        )
    return camera.X_PB.GetDeterministicValue()


def _add_camera(builder: DiagramBuilder, scene_graph, camera, X_WB: RigidTransform,
                X_CE: RigidTransform | None) -> None:
    """An ``RgbdSensor`` with body pose X_WB; exports ``.rgb_image_ideal``,
    ``.depth_image_ideal``, ``.label_image``, ``.X_WC_true`` (the colour
    camera's pose) and ``.X_WC`` (that pose as calibrated: X_WC X_CE)."""
    color, depth = camera.MakeCameras()
    sensor = builder.AddNamedSystem(
        f"rgbd_sensor_{camera.name}",
        RgbdSensor(parent_id=scene_graph.world_frame_id(), X_PB=X_WB,
                   color_camera=color, depth_camera=depth),
    )
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    builder.ExportOutput(sensor.color_image_output_port(), f"{camera.name}.rgb_image_ideal")
    builder.ExportOutput(sensor.depth_image_32F_output_port(),
                         f"{camera.name}.depth_image_ideal")
    builder.ExportOutput(sensor.label_image_output_port(), f"{camera.name}.label_image")
    X_WC = X_WB @ camera.X_BC.GetDeterministicValue()
    for name, X in (("X_WC_true", X_WC), ("X_WC", X_WC if X_CE is None else X_WC @ X_CE)):
        pose = builder.AddNamedSystem(
            f"{camera.name}_pose" if name == "X_WC" else f"{camera.name}_true_pose",
            ConstantValueSource(AbstractValue.Make(X)))
        builder.ExportOutput(pose.get_output_port(), f"{camera.name}.{name}")


def _export_ground_truth(builder: DiagramBuilder, plant: MultibodyPlant, scene_graph) -> None:
    """The simulator's ground truth as outputs: ``plant_state``, ``body_poses``,
    ``contact_results``, ``query_object``."""
    builder.ExportOutput(plant.get_state_output_port(), "plant_state")
    builder.ExportOutput(plant.get_body_poses_output_port(), "body_poses")
    builder.ExportOutput(plant.get_contact_results_output_port(), "contact_results")
    builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")


def station_plant(station: Diagram) -> MultibodyPlant:
    """The station's MultibodyPlant."""
    return station.GetSubsystemByName("plant")


def camera_pose(scenario: Scenario, key: str) -> RigidTransform:
    """X_WC of the colour frame of the scenario's camera ``key``, where it truly
    is: its ``camera_poses`` entry, else its ``X_PB`` (the world its parent)."""
    if key in scenario.camera_poses:
        return scenario.camera_poses[key].rigid_transform()
    camera = scenario.cameras[key]
    return _camera_body_pose(key, camera) @ camera.X_BC.GetDeterministicValue()


def camera_intrinsics(scenario: Scenario, camera: str = "camera0") -> np.ndarray:
    """K (3x3, px) of the colour image of the scenario's camera ``camera``."""
    for key, config in scenario.cameras.items():
        if config.name == camera or key == camera:
            color, _ = config.MakeCameras()
            return np.asarray(color.core().intrinsics().intrinsic_matrix())
    raise ScenarioError(f"cameras: no camera named '{camera}'")


def body_render_labels(station: Diagram, names) -> dict[int, str]:
    """Render label value -> body name for the bodies ``names`` (each named
    like its model instance): what the camera's label image shows. MultibodyPlant
    labels every geometry with its body's index."""
    plant = station_plant(station)
    return {int(plant.GetBodyByName(n, plant.GetModelInstanceByName(n)).index()): n for n in names}
