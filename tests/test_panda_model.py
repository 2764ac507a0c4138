"""The Panda model against Franka's published kinematics and limits."""

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from orion_drake.policy.ik import PANDA_URL, PandaKinematics
from orion_drake.resources import add_models_package

FRANKA_Q_MIN = [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
FRANKA_Q_MAX = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
FRANKA_V_MAX = [2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100]
FRANKA_TAU_MAX = [87, 87, 87, 87, 12, 12, 12]


def _dh_flange(q):
    """Franka's modified DH table (Craig convention), flange pose in the base."""
    a = [0, 0, 0, 0.0825, -0.0825, 0, 0.088, 0]
    d = [0.333, 0, 0.316, 0, 0.384, 0, 0, 0.107]
    alpha = [0, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2, 0]
    T = np.eye(4)
    for i in range(8):
        theta = q[i] if i < 7 else 0.0
        ca, sa, ct, st = np.cos(alpha[i]), np.sin(alpha[i]), np.cos(theta), np.sin(theta)
        T = T @ np.array([[ct, -st, 0, a[i]],
                          [st * ca, ct * ca, -sa, -d[i] * sa],
                          [st * sa, ct * sa, ca, d[i] * ca],
                          [0, 0, 0, 1]])
    return T


@pytest.fixture(scope="module")
def panda_plant():
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.001)
    parser = Parser(plant)
    add_models_package(parser.package_map())
    (model,) = parser.AddModels(url=PANDA_URL)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("panda_link0"))
    plant.Finalize()
    diagram = builder.Build()
    return diagram, plant, scene_graph, model


def test_joint_limits_match_franka(panda_plant):
    _, plant, _, _ = panda_plant
    for i in range(7):
        joint = plant.GetJointByName(f"panda_joint{i + 1}")
        assert joint.position_lower_limits()[0] == pytest.approx(FRANKA_Q_MIN[i])
        assert joint.position_upper_limits()[0] == pytest.approx(FRANKA_Q_MAX[i])
        assert joint.velocity_upper_limits()[0] == pytest.approx(FRANKA_V_MAX[i])
        actuator = plant.GetJointActuatorByName(f"panda_motor{i + 1}")
        assert actuator.effort_limit() == pytest.approx(FRANKA_TAU_MAX[i])
    for name in ("panda_finger_joint1", "panda_finger_joint2"):
        joint = plant.GetJointByName(name)
        assert joint.position_lower_limits()[0] == 0.0
        assert joint.position_upper_limits()[0] == pytest.approx(0.04)


def test_forward_kinematics_matches_dh_table():
    kin = PandaKinematics()
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(kin.q_lower, kin.q_upper)
        T_flange = _dh_flange(q)
        # Tool = flange, turned -pi/4 about z, then 0.1034 m along z.
        X_WG = kin.X_WG(q)
        np.testing.assert_allclose(X_WG.translation(),
                                   T_flange[:3, :3] @ [0, 0, 0.1034] + T_flange[:3, 3], atol=1e-9)
        np.testing.assert_allclose(X_WG.rotation().col(2), T_flange[:3, 2], atol=1e-9)


def test_home_tool_pose_is_the_known_one(scenario):
    kin = PandaKinematics()
    X_WG = kin.X_WG(np.array(scenario.panda.q_home))
    # The Panda's "ready" pose: flange at (0.307, 0, 0.590), hand pointing down.
    np.testing.assert_allclose(X_WG.translation(), [0.307, 0.0, 0.590 - 0.1034], atol=1e-3)
    np.testing.assert_allclose(X_WG.rotation().col(2), [0, 0, -1], atol=1e-6)


def test_masses_and_no_self_collision_at_home(panda_plant, scenario):
    diagram, plant, scene_graph, model = panda_plant
    total = sum(plant.get_body(b).default_mass() for b in plant.GetBodyIndices(model))
    assert 17.0 < total < 21.0  # Franka: about 18 kg arm, 0.7 kg hand.
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, np.r_[scenario.panda.q_home, 0.04, 0.04])
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    assert query.ComputePointPairPenetration() == []
    # Fingers closed: pads touch each other, but the pair is filtered.
    plant.SetPositions(plant_context, np.r_[scenario.panda.q_home, 0.0, 0.0])
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    assert query.ComputePointPairPenetration() == []


def test_ik_reaches_and_respects_limits():
    kin = PandaKinematics()
    rng = np.random.default_rng(5)
    for _ in range(5):
        q_true = rng.uniform(kin.q_lower * 0.8, kin.q_upper * 0.8)
        q_true[3] = rng.uniform(-2.8, -0.5)
        X = kin.X_WG(q_true)
        if X.translation()[2] < 0.1:
            continue
        q = kin.solve(X, q_seed=q_true + 0.05)
        assert np.all(q >= kin.q_lower - 1e-6) and np.all(q <= kin.q_upper + 1e-6)
        np.testing.assert_allclose(kin.X_WG(q).translation(), X.translation(), atol=2.5e-3)
