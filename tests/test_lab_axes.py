"""The lab's difficulties (issue 22): sensor models, calibration error,
physical variation, disturbances, their axes and severities, and what the
policy does about them."""

import json

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator

from orion_drake.disturbances import approach_windows, carry_windows
from orion_drake.errors import OrionError, ScenarioError
from orion_drake.evaluate import _figures, _jobs, summarize, summary_table
from orion_drake.policy.config import PerceptionConfig
from orion_drake.policy.measured_view import leveling_transform, measured_view
from orion_drake.scenario import ObjectPhysics, Pose, check_scenario, load_scenario
from orion_drake.sensors import (
    ColourNoiseConfig,
    DepthNoiseConfig,
    SensorModelConfig,
    depth_sigma,
    measure_colour,
    measure_depth,
    noise_rng,
)
from orion_drake.station import MakeStation, apply_physics, station_plant
from orion_drake.tasks import get_task
from orion_drake.variation import (
    AXES,
    KNOWN_AXES,
    apply_variation,
    parse_axes,
    parse_severities,
    sample_variation,
)

K = np.array([[615.0, 0.0, 319.5], [0.0, 615.0, 239.5], [0.0, 0.0, 1.0]])


def _wall(z: float = 1.0, shape=(120, 160)) -> np.ndarray:
    return np.full(shape, z, np.float32)


# --- the sensor models --------------------------------------------------------------------------

def test_depth_noise_grows_with_the_square_of_range_and_is_quantised():
    config = DepthNoiseConfig(edge_invalid_probability=0, flying_pixel_probability=0,
                              dropout_probability=0, dark_invalid_probability=0)
    lum = np.ones((120, 160))
    for z in (0.6, 1.2):
        measured = measure_depth(_wall(z), lum, K, config, noise_rng(1, 0.0))
        assert np.std(measured) == pytest.approx(float(depth_sigma(z, config)), rel=0.15)
        assert np.allclose(measured * 1000, np.round(measured * 1000), atol=1e-3)  # 1 mm steps
    # The white paper's figure: 3.6 mm at 1 m.
    assert float(depth_sigma(1.0, config)) == pytest.approx(0.0036, abs=0.0002)


def test_depth_has_holes_and_flying_pixels_at_edges_and_on_dark_surfaces():
    depth = _wall(1.0)
    depth[:, 80:] = 0.7                              # a step of 30 cm
    lum = np.ones(depth.shape)
    lum[:40, :40] = 0.01                             # a dark patch
    config = DepthNoiseConfig(subpixel=0.0, dropout_probability=0.0)
    measured = measure_depth(depth, lum, K, config, noise_rng(2, 0.5))
    edge = measured[:, 79:81]
    assert (edge == 0).mean() > 0.3
    between = (edge > 0.72) & (edge < 0.98)
    assert between.any(), "flying pixels lie between the two sides"
    assert (measured[:40, :40] == 0).mean() > 0.3
    assert (measured[60:, 10:60] == 0).mean() == 0   # lit flat wall: all measured


def test_misregistration_shifts_depth_against_colour():
    depth = _wall(1.0)
    depth[:, 80:] = 0.7
    config = DepthNoiseConfig(subpixel=0.0, edge_invalid_probability=0, flying_pixel_probability=0,
                              dropout_probability=0, shift_px=[3.0, 0.0])
    measured = measure_depth(depth, np.ones(depth.shape), K, config, noise_rng(0, 0.0))
    assert measured[50, 82] == pytest.approx(1.0) and measured[50, 84] == pytest.approx(0.7)


def test_measured_images_are_deterministic_in_seed_and_time():
    config = DepthNoiseConfig()
    a = measure_depth(_wall(), np.ones((120, 160)), K, config, noise_rng(5, 1.25))
    b = measure_depth(_wall(), np.ones((120, 160)), K, config, noise_rng(5, 1.25))
    c = measure_depth(_wall(), np.ones((120, 160)), K, config, noise_rng(5, 1.30))
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_colour_gain_noise_and_motion_blur_of_the_robot():
    rgb = np.zeros((60, 80, 3), np.uint8)
    rgb[:, :, :] = 100
    rgb[20:40, 40] = 250                             # a thin bright line on the robot
    robot = np.zeros((60, 80), bool)
    robot[15:45, 30:50] = True
    config = ColourNoiseConfig(gain=[1.2, 1.0, 0.8], read_noise=0.01, shot_noise=0.0)
    out = measure_colour(rgb, config, noise_rng(0, 0.0), robot, blur_px=7)
    ratios = out[:10, :20].reshape(-1, 3).mean(axis=0) / 100
    np.testing.assert_allclose(ratios, [1.2, 1.0, 0.8], atol=0.02)
    assert 1.5 < out[:10, :20, 1].std() < 4.0       # read noise of 0.01 (2.55 levels)
    assert out[30, 40, 1] < 200 and out[30, 37, 1] > 110   # the line smeared sideways


# --- the station ---------------------------------------------------------------------------------

def _lab_scenario():
    scenario = load_scenario("mug_on_coaster")
    scenario.sensor_models["camera0"] = SensorModelConfig(seed=3, depth=DepthNoiseConfig(),
                                                          colour=ColourNoiseConfig())
    X_CE = RigidTransform(RollPitchYaw(0.02, -0.01, 0.03), [0.01, -0.005, 0.004])
    scenario.calibration.camera_pose_errors["camera0"] = Pose.of(X_CE)
    scenario.calibration.joint_offsets = [0.005, -0.004, 0.003, 0.006, -0.002, 0.004, -0.006]
    scenario.physics["mug"] = ObjectPhysics(mass_scale=1.3, friction=0.35,
                                            com_offset=[0.01, 0.0, 0.0])
    check_scenario(scenario)
    return scenario, X_CE


def test_station_measures_with_its_sensor_model_and_reports_its_calibration():
    scenario, X_CE = _lab_scenario()
    station = MakeStation(scenario)
    context = station.CreateDefaultContext()
    ideal = station.GetOutputPort("camera0.depth_image_ideal").Eval(context).data[..., 0]
    measured = station.GetOutputPort("camera0.depth_image").Eval(context).data[..., 0]
    both = np.isfinite(ideal) & (ideal > 0) & (measured > 0)
    error = np.abs(measured[both] - ideal[both])
    assert 0.0005 < np.median(error) < 0.006
    X_true = station.GetOutputPort("camera0.X_WC_true").Eval(context)
    X_told = station.GetOutputPort("camera0.X_WC").Eval(context)
    assert np.allclose((X_true @ X_CE).GetAsMatrix4(), X_told.GetAsMatrix4())


def test_encoder_offsets_are_reported_and_servoed():
    """The arm reports q + offset and its controller servos that to the
    command: the true joints end at the command less the offset."""
    scenario, _ = _lab_scenario()
    station = MakeStation(scenario)
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    q_goal = np.array(scenario.panda.q_home) + 0.1
    station.GetInputPort("panda.desired_state").FixValue(context, np.r_[q_goal, np.zeros(7)])
    station.GetInputPort("hand.position_command").FixValue(context, [0.04])
    simulator.AdvanceTo(2.0)
    offsets = np.array(scenario.calibration.joint_offsets)
    reported = station.GetOutputPort("panda.state_estimated").Eval(context)[:7]
    plant = station_plant(station)
    true = plant.GetPositions(plant.GetMyContextFromRoot(context),
                              plant.GetModelInstanceByName("panda"))[:7]
    np.testing.assert_allclose(reported - true, offsets, atol=1e-9)
    np.testing.assert_allclose(reported, q_goal, atol=0.01)


def test_object_physics_sets_mass_centre_of_mass_and_friction():
    scenario, _ = _lab_scenario()
    station = MakeStation(scenario)
    context = station.CreateDefaultContext()
    apply_physics(station, context, scenario)
    plant = station_plant(station)
    mug = plant.GetBodyByName("mug")
    plant_context = plant.GetMyContextFromRoot(context)
    assert mug.get_mass(plant_context) == pytest.approx(1.3 * mug.default_mass())
    com = mug.CalcCenterOfMassInBodyFrame(plant_context)
    assert com[0] == pytest.approx(mug.default_com()[0] + 0.01)
    inspector = station.GetSubsystemByName("scene_graph").model_inspector()
    for geometry in plant.GetCollisionGeometriesForBody(mug):
        mu = inspector.GetProximityProperties(geometry).GetProperty("material", "coulomb_friction")
        assert mu.static_friction() == pytest.approx(0.35)


def test_physics_axis_draws_the_varied_objects_size_from_its_instance_range():
    """The mug's radius and height come from the instance axis's range, its
    colour stays the robot's, and the plant holds a mug of that size and mass."""
    task = get_task("mug_on_coaster")
    layout = task.sample_layout(5)
    sizes = []
    for seed in range(6):
        v = sample_variation(task, seed, ("layout", "physics"), layout)
        d = v.resized.demo_object
        assert v.resized.description == task.variants.demo_object().description
        assert 0.028 <= d.grasp_radius <= 0.036 and 0.080 <= d.height <= 0.100
        sizes.append((d.grasp_radius, d.height))
    assert len(set(sizes)) == 6
    half = sample_variation(task, 0, ("layout", "physics"), layout, severity=0.5).resized
    full = sample_variation(task, 0, ("layout", "physics"), layout).resized
    nominal = task.variants.demo_object()
    assert half.demo_object.height == pytest.approx((nominal.height + full.demo_object.height) / 2)
    assert sample_variation(task, 0, ("layout", "physics"), layout, severity=0).resized is None
    assert sample_variation(task, 0, ("layout", "physics", "instance"), layout).resized is None
    station = MakeStation(apply_variation(load_scenario(task.scenario), v))
    plant = station_plant(station)
    mug = plant.GetBodyByName("mug")
    assert mug.default_mass() == pytest.approx(v.resized.mass)
    inspector = station.GetSubsystemByName("scene_graph").model_inspector()
    top = max(inspector.GetPoseInFrame(g).translation()[2] + _half_height(inspector.GetShape(g))
              for g in plant.GetCollisionGeometriesForBody(mug))
    assert top == pytest.approx(v.resized.demo_object.height, abs=0.003)
    assert v.to_json()["physics"]["size"]["height"] == pytest.approx(v.resized.demo_object.height, abs=1e-4)


def _half_height(shape) -> float:
    """Half the z extent of a box or cylinder in its own frame, m."""
    return shape.height() / 2 if hasattr(shape, "height") else shape.length() / 2


def _table_with_box(shift_px: int = 0, arm_rows: slice | None = None, noise: float = 0.0,
                    seed: int = 0):
    """(depth image, box mask): a table at 1 m with a box face 10 cm nearer
    (60 x 60 px, shifted ``shift_px`` to the right), an arm 30 cm nearer over
    ``arm_rows``, and Gaussian depth noise of ``noise`` m."""
    depth = np.full((240, 320), 1.0)
    mask = np.zeros(depth.shape, bool)
    mask[90:150, 130 + shift_px:190 + shift_px] = True
    depth[mask] = 0.9
    if arm_rows is not None:
        depth[arm_rows, 100:220] = 0.6
    depth += np.random.default_rng(seed).normal(0.0, noise, depth.shape)
    return depth, mask


def test_grasp_watch_sees_a_target_that_left_its_place_and_not_one_hidden_by_the_arm():
    from orion_drake.policy.config import GraspWatchConfig
    from orion_drake.policy.grasp_watch import target_gone, watch_pixels, watch_target

    config = GraspWatchConfig()
    before, mask = _table_with_box(noise=0.003)
    v, u = watch_pixels(mask, config)
    assert len(v) <= config.max_pixels and mask[v, u].all()
    assert v.min() >= 90 + config.erode_px and u.max() <= 189 - config.erode_px   # edges left out
    watched = watch_target("o0", mask, before, 0.003, config)
    assert watched.tolerance == pytest.approx(0.015)
    assert not target_gone(watched, _table_with_box(noise=0.003, seed=1)[0], config)[0]
    # The arm over the target hides most of it: no verdict of "gone".
    hidden, _ = _table_with_box(arm_rows=slice(80, 140), noise=0.003, seed=2)
    assert not target_gone(watched, hidden, config)[0]
    # Pushed by a third of its width: the table shows through where it stood.
    gone, share, seen = target_gone(watched, _table_with_box(shift_px=20, seed=3)[0], config)
    assert gone and 0.25 <= share <= 0.45 and seen >= config.min_pixels
    # Much noisier depth raises the tolerance with it (3 x the noise).
    noisy = watch_target("o0", mask, before, 0.01, config)
    assert noisy.tolerance == pytest.approx(0.03)
    assert not target_gone(noisy, _table_with_box(noise=0.01, seed=4)[0], config)[0]
    assert watch_target("o0", np.zeros_like(mask), before, 0.0, config) is None


def test_a_step_cut_short_remembers_its_target_where_it_was_seen():
    """Perception's prior after a cut: the target where its decision saw it,
    not at the goal the step would have put it on (where a fragment of the
    reference would then be taken for it)."""
    from orion_drake.policy.step_planning import DecisionView
    from orion_drake.systems.sequencer import OrionSequencer, SequencerState

    q_home = np.array([0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398])
    seq = OrionSequencer(q_home)
    context = seq.CreateDefaultContext()
    seq.GetInputPort("panda.state").FixValue(context, np.r_[q_home + 0.1, np.zeros(7)])
    seen = np.random.default_rng(0).normal([0.55, -0.1, 0.05], 0.01, size=(50, 3))
    none = np.zeros((0, 3))
    view = DecisionView(0, "o0", "o1", {"o0": seen}, none, none, None, np.zeros((2, 1, 3)),
                        none, [np.eye(4)])
    s = SequencerState("execute", memory={"o0": np.array([0.4, 0.25, 0.08]),
                                          "o1": np.array([0.4, 0.25, 0.03])},
                       view=view, decisions=({"time_s": 0.5},))
    seq._cut_short(context, context.get_mutable_state(), s, "the target left its place")
    after = seq.GetOutputPort("mode").Eval(context)
    assert after.mode == "reset" and after.decisions[0]["cut_short"]["why"] == "the target left its place"
    np.testing.assert_allclose(after.memory["o0"], seen.mean(axis=0))
    np.testing.assert_allclose(after.memory["o1"], [0.4, 0.25, 0.03])


def test_lab_fields_name_what_is_wrong():
    scenario, _ = _lab_scenario()
    scenario.physics["teapot"] = ObjectPhysics()
    with pytest.raises(ScenarioError, match="physics.teapot"):
        check_scenario(scenario)
    scenario, _ = _lab_scenario()
    scenario.calibration.joint_offsets = [0.0, 0.1]
    with pytest.raises(ScenarioError, match="joint_offsets"):
        check_scenario(scenario)


# --- axes and severity ---------------------------------------------------------------------------

def test_axes_lab_and_all_and_severities_parse():
    assert parse_axes("all") == AXES
    assert parse_axes("lab") == KNOWN_AXES
    assert parse_axes("all,disturbance") == AXES + ("disturbance",)
    assert parse_axes("layout,depth_noise") == ("layout", "depth_noise")
    with pytest.raises(OrionError, match="unknown axis 'noise'"):
        parse_axes("layout,noise")
    assert parse_severities("0,0.5,1,2") == (0.0, 0.5, 1.0, 2.0)
    for bad in ("x", "-1", ""):
        with pytest.raises(OrionError, match="--severity"):
            parse_severities(bad)


def test_lab_axes_scale_with_severity_and_draw_from_their_own_streams():
    task = get_task("mug_on_coaster")
    layout = task.sample_layout(4)
    alone = sample_variation(task, 4, ("layout", "depth_noise"), layout)
    lab = sample_variation(task, 4, KNOWN_AXES, layout)
    assert alone.sensor == lab.sensor               # another axis does not move its draw
    assert lab.X_CE is not None and len(lab.joint_offsets) == 7
    assert max(abs(v) for v in lab.joint_offsets) <= np.radians(0.5)
    assert set(lab.physics) == set(task.objects)
    assert all(0.3 <= p.friction <= 1.0 and 0.7 <= p.mass_scale <= 1.3 for p in lab.physics.values())
    assert lab.disturbance.kind in ("push", "knock") and 0.03 <= lab.disturbance.distance <= 0.10
    none = sample_variation(task, 4, KNOWN_AXES, layout, severity=0.0)
    assert none.sensor.depth.subpixel == 0 and none.X_CE.translation().tolist() == [0, 0, 0]
    assert all(p.mass_scale == 1 for p in none.physics.values())
    assert none.disturbance.distance == 0
    scenario = apply_variation(load_scenario(task.scenario), lab)
    assert "camera0" in scenario.sensor_models and scenario.calibration.joint_offsets
    json.dumps(lab.to_json())


# --- the policy's answers ------------------------------------------------------------------------

def _table_depth(X_WC: RigidTransform, shape=(240, 320)) -> np.ndarray:
    """Depth (m) of the table z = 0 seen from X_WC with K's centre halved."""
    Kh = K.copy()
    Kh[:2] /= 2
    v, u = np.mgrid[:shape[0], :shape[1]]
    rays_C = np.stack([(u - Kh[0, 2]) / Kh[0, 0], (v - Kh[1, 2]) / Kh[1, 1], np.ones(shape)], -1)
    R, p = X_WC.rotation().matrix(), X_WC.translation()
    rays_W = rays_C @ R.T
    t = -p[2] / rays_W[..., 2]
    return np.where(t > 0, t, 0.0).astype(np.float32), Kh


def test_a_miscalibrated_camera_is_levelled_to_the_table_it_sees():
    from orion_drake.geometry import look_at

    X_WC_true = look_at(np.array([1.0, 0.2, 0.6]), np.array([0.45, 0.0, 0.0]))
    depth, Kh = _table_depth(X_WC_true)
    config = PerceptionConfig()
    ideal = measured_view(depth, Kh, X_WC_true, None, config)
    assert not ideal.filtered and not ideal.replaned and ideal.X_WC is X_WC_true
    X_CE = RigidTransform(RollPitchYaw(np.radians(1.5), np.radians(-1.0), 0.0), [0.0, 0.0, 0.01])
    told = X_WC_true @ X_CE
    view = measured_view(depth, Kh, told, None, config)
    assert view.replaned and view.tilt_deg > 1.0
    # Table points through the corrected pose lie on z = 0 again.
    from orion_drake.geometry import depth_to_points

    p_C, _ = depth_to_points(depth, Kh, stride=8)
    z_before = np.abs(told.multiply(p_C.T)[2]).max()
    z_after = np.abs(view.X_WC.multiply(p_C.T)[2]).max()
    assert z_before > 0.01 and z_after < 0.002


def test_a_noisy_view_is_filtered_and_its_objects_cut_higher():
    from orion_drake.geometry import look_at

    X_WC = look_at(np.array([1.0, 0.2, 0.6]), np.array([0.45, 0.0, 0.0]))
    depth, Kh = _table_depth(X_WC)
    typical = DepthNoiseConfig()
    noisy = measure_depth(depth, np.ones(depth.shape), Kh, typical, noise_rng(0, 0.0))
    view = measured_view(noisy, Kh, X_WC, None, PerceptionConfig())
    raw = measured_view(noisy, Kh, X_WC, None, PerceptionConfig(filter_above_noise=1.0))
    assert view.filtered and not raw.filtered
    assert view.table_noise < 0.8 * raw.table_noise   # the white half is filtered out
    # At the datasheet's bound (2 % at 2 m), objects are cut higher over the table.
    bound = DepthNoiseConfig(subpixel=0.22)
    noisy = measure_depth(depth, np.ones(depth.shape), Kh, bound, noise_rng(0, 0.0))
    view = measured_view(noisy, Kh, X_WC, None, PerceptionConfig())
    assert view.filtered and view.min_height > PerceptionConfig().min_object_height


def test_leveling_transform_maps_a_tilted_plane_onto_the_table():
    n = np.array([0.02, -0.01, 1.0])
    n /= np.linalg.norm(n)
    centre = np.array([0.5, 0.1, 0.012])
    X = leveling_transform(n, centre)
    a = np.cross(n, [1.0, 0.0, 0.0])
    for p in (centre, centre + 0.2 * a / np.linalg.norm(a)):
        assert abs(X.multiply(p)[2]) < 1e-9


# --- disturbances and their summary --------------------------------------------------------------

def test_approach_and_carry_windows_come_from_the_plans_phases():
    labels = ["start", "pre_grasp", "pre_grasp", "grasp", "grasp", "carry", "carry", "release",
              "retreat", "pre_grasp", "grasp", "carry"]
    times = np.arange(len(labels), dtype=float)
    assert approach_windows(labels, times) == [(0.0, 2.0, 4), (8.0, 9.0, 10)]
    assert carry_windows(labels, times) == [(4.0, 6.0, 6), (10.0, 11.0, 11)]


def test_a_severity_sweep_is_summarised_and_drawn(tmp_path):
    rows = [{"task": t, "seed": s, "policy": "orion", "severity": v, "success": s < 3 - v,
             "failure_mode": None if s < 3 - v else "missed_grasping", "axes": {"axes": []},
             "demo_setting": "kitchen"}
            for t in ("a", "b") for s in range(3) for v in (0.0, 1.0, 2.0)]
    rows[0]["disturbance"], rows[0]["recoveries"] = {"applied": True, "kind": "push"}, 1
    summary = summarize(rows, "orion")
    assert [summary["by_severity"][v]["average_rate"] for v in ("0", "1", "2")] == \
        pytest.approx([1.0, 2 / 3, 1 / 3], abs=1e-3)
    assert summary["disturbances"]["push"] == {"applied": 1, "successes": 1, "recovered": 1}
    assert "success by severity" in summary_table(summary)
    _figures(rows, summary, tmp_path)
    assert (tmp_path / "severity.png").stat().st_size > 1000
    jobs = _jobs(["a"], range(2), [0.0, 1.0], {("a", 0, 0.0)}, {}, {"policy": "orion"},
                 ("kitchen",), True)
    assert [(j["seed"], j["severity"]) for j in jobs] == [(0, 1.0), (1, 0.0), (1, 1.0)]


def test_a_pushed_mug_is_found_again_and_set_on_the_coaster(tmp_path):
    """The push moves the mug while the arm approaches it (seed 1 draws a
    push of 6.9 cm): the look from the pre-grasp pose sees it gone, the step
    is cut short there, the policy looks again, plans the step again and
    succeeds. The recording shows the push, the cut and the retry."""
    from orion_drake.rollout import run_episode
    from orion_drake.station import StartMeshcat

    meshcat = StartMeshcat()
    r = run_episode("mug_on_coaster", "orion", 1, axes=("layout", "disturbance"), progress=False,
                    meshcat=meshcat, record=tmp_path / "push.html")
    record = r.details["disturbance"]
    assert record["applied"] and record["kind"] == "push" and record["moved_m"] > 0.03
    assert np.linalg.norm(np.subtract(record["p_WO"], record["p_WO_from"])[:2]) == \
        pytest.approx(record["moved_m"], abs=1e-3)
    cut = [k for k, d in enumerate(r.decisions) if "cut_short" in d]
    retry = [k for k, d in enumerate(r.decisions) if d.get("retry")]
    assert cut and retry and r.details["recoveries"] >= 1 and r.success, r.reason
    # Seen at the pre-grasp pose, before the fingers could knock it over.
    first = r.decisions[cut[0]]
    assert first["cut_short"]["phase"] == "grasp" and "left its place" in first["cut_short"]["why"]
    assert first["grasp_watch"]["gone_share"] >= 0.25
    assert all(d["grasp_watch"]["gone_share"] < 0.25 for d in r.decisions[cut[0] + 1:]
               if "grasp_watch" in d)
    assert meshcat.HasPath("/orion_lab/disturbance/path")
    assert meshcat.HasPath(f"/orion_policy/decision_{cut[0]}/cut_short")
    assert meshcat.HasPath(f"/orion_policy/decision_{retry[0]}/retry")
    assert not meshcat.HasPath(f"/orion_policy/decision_{cut[0]}/retry")
    assert (tmp_path / "push.html").stat().st_size > 0
    json.dumps(r.to_json())


def test_the_decision_log_says_how_the_camera_was_corrected():
    """With a miscalibrated, noisy camera the first decision records the
    filter, the levelling and the correction against the arm."""
    from orion_drake.rollout import run_episode

    r = run_episode("mug_on_coaster", "orion", 0, axes=("layout", "depth_noise", "calibration"),
                    progress=False, time_limit=1.0)
    camera = r.decisions[0]["camera"]
    assert camera["filtered"] and camera["replaned"] and camera["self_calibration"]["applied"]
    json.dumps(r.to_json())


def _robot_view(X_CE=None):
    """(depth, K, reported X_WC, true X_WC, robot mask, q) of the mug scene's
    first view, the camera's reported pose off by ``X_CE``."""
    from orion_drake.policy.ik import PandaKinematics
    from orion_drake.policy.scene import robot_pixels
    from orion_drake.station import camera_intrinsics
    from orion_drake.tasks.base import set_layout

    scenario = load_scenario("mug_on_coaster")
    if X_CE is not None:
        scenario.calibration.camera_pose_errors["camera0"] = Pose.of(X_CE)
    station = MakeStation(scenario)
    context = station.CreateDefaultContext()
    plant = station_plant(station)
    set_layout(plant, plant.GetMyMutableContextFromRoot(context),
               get_task("mug_on_coaster").sample_layout(0))
    depth = station.GetOutputPort("camera0.depth_image").Eval(context).data[..., 0].copy()
    X_told = station.GetOutputPort("camera0.X_WC").Eval(context)
    X_true = station.GetOutputPort("camera0.X_WC_true").Eval(context)
    K_cam, q = camera_intrinsics(scenario), np.array(scenario.panda.q_home)
    mask = robot_pixels(np.nan_to_num(depth, posinf=0.0), K_cam, X_told,
                        PandaKinematics().link_origins(q))
    return depth, K_cam, X_told, X_true, mask, q


def test_the_camera_is_calibrated_again_against_the_arm_it_sees():
    """A camera 1.1 cm and 2.2 deg off puts the table's points up to 3 cm
    off; registering the arm's points onto its surface brings them within
    5 mm. With the true pose nothing is changed."""
    from orion_drake.policy.self_calibration import RobotSurface, self_calibrate

    surface = RobotSurface()
    table = np.array([[x, y, 0.0] for x in (0.35, 0.5, 0.65) for y in (-0.2, 0.0, 0.2)])

    def worst(X_est, X_true):
        return np.max(np.linalg.norm((X_est @ X_true.inverse()).multiply(table.T).T - table, axis=1))

    depth, K_cam, X_told, X_true, mask, q = _robot_view(
        RigidTransform(RollPitchYaw(np.radians([1.0, -1.2, 1.5])), [0.008, -0.006, 0.005]))
    result = self_calibrate(depth, K_cam, X_told, mask, surface, q, PerceptionConfig())
    assert worst(X_told, X_true) > 0.02
    assert result.applied and worst(result.X_WC, X_true) < 0.005
    depth, K_cam, X_told, X_true, mask, q = _robot_view()
    result = self_calibrate(depth, K_cam, X_told, mask, surface, q, PerceptionConfig())
    assert not result.applied and result.X_WC is X_told and result.fitness > 0.95


@pytest.mark.slow
def test_a_mug_knocked_out_of_the_hand_is_picked_up_again():
    """Seed 2 draws a knock during the carry: the hand closes on nothing, the
    step is cut short, and the retry puts the mug on the coaster."""
    from orion_drake.rollout import run_episode

    r = run_episode("mug_on_coaster", "orion", 2, axes=("layout", "disturbance"), progress=False)
    record = r.details["disturbance"]
    assert record["applied"] and record["kind"] == "knock"
    cut = [d["cut_short"] for d in r.decisions if "cut_short" in d]
    assert cut and cut[0]["phase"] == "carry"
    assert r.details["recoveries"] >= 1 and r.success, r.reason


@pytest.mark.parametrize("module, args, needle", [
    ("run", ["--axes", "layout,wind", "--no-record"], "--axes: unknown axis 'wind'"),
    ("run", ["--severity", "-1", "--no-record"], "--severity"),
    ("evaluate", ["--axes", "lab", "--severity", "1,x", "--out", "OUT"], "--severity"),
])
def test_cli_bad_axes_or_severity_exit_2(capsys, tmp_path, module, args, needle):
    import importlib

    main = importlib.import_module(f"orion_drake.{module}").main
    args = [str(tmp_path / "r") if a == "OUT" else a for a in args]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err


def test_a_bad_filter_size_is_named(tmp_path):
    from orion_drake.policy.config import load_policy_config

    path = tmp_path / "policy.yaml"
    path.write_text("perception: {filter_size_px: 4}\n")
    with pytest.raises(OrionError, match="perception.filter_size_px: must be 3 or 5"):
        load_policy_config(path)


def test_the_lab_benchmark_refuses_an_unknown_part_before_any_trial(tmp_path):
    from benchmarks.lab import main as lab_main

    with pytest.raises(OrionError, match="unknown part or sweep axis 'wind'"):
        lab_main(["--out", str(tmp_path / "lab"), "--first-seed", "0", "--parts", "ideal,wind"])
    assert not (tmp_path / "lab").exists()
