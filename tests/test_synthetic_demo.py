"""Synthesized human demonstrations: format, ground truth consistent with the
pixels, the three settings, occlusion by the hand."""

import json
import subprocess
import sys

import numpy as np
import pytest
from pydrake.math import RigidTransform

from orion_drake.scenario import load_scenario
from orion_drake.synth.demonstrator import DemoScene, DemoSpec, add_depth_noise, plan_demo
from orion_drake.tasks.mug_on_coaster import COASTER_THICKNESS
from orion_drake.video import open_demo, validate_demo

SETTINGS = ["kitchen", "office", "outdoor"]


def _project(camera, X_WC, p_W):
    p_C = np.linalg.inv(X_WC) @ np.r_[p_W, 1.0]
    u = camera.fx * p_C[0] / p_C[2] + camera.cx
    v = camera.fy * p_C[1] / p_C[2] + camera.cy
    return int(round(u)), int(round(v)), p_C[2]


@pytest.mark.parametrize("setting", SETTINGS)
def test_demo_passes_the_format_validator(demos, setting):
    report = validate_demo(demos[setting])
    assert report["frames"] >= 140 and report["fps"] == 30.0 and report["depth"] and report["gt"]
    demo = open_demo(demos[setting])
    assert (demo.camera.width, demo.camera.height) == (640, 480)
    assert demo.meta["objects"] == ["blue mug", "cork coaster"]


@pytest.mark.parametrize("setting", SETTINGS)
def test_ground_truth_matches_the_pixels(demos, setting):
    demo = open_demo(demos[setting])
    gt, cam = demo.gt, demo.camera
    step = gt["steps"][0]
    assert step["target"] == "mug" and step["reference"] == "coaster"
    assert step["grasp_frame"] < step["motion_start_frame"] < step["motion_end_frame"] < step["release_frame"]
    grip = np.array(gt["hand"]["grip_closed"])
    assert grip[step["grasp_frame"]:step["release_frame"]].all()
    assert not grip[:step["grasp_frame"]].any() and not grip[step["release_frame"]:].any()

    X_WM = [np.array(x).reshape(4, 4) for x in gt["objects"]["mug"]["X_WO"]]
    X_WK = np.array(gt["objects"]["coaster"]["X_WO"][0]).reshape(4, 4)
    # At rest on the table at the start, upright on the coaster at the end.
    assert abs(X_WM[0][2, 3]) < 1e-6 and X_WM[0][2, 2] > 0.999
    assert X_WM[-1][2, 3] == pytest.approx(COASTER_THICKNESS, abs=1e-6) and X_WM[-1][2, 2] > 0.999
    assert np.hypot(*(X_WM[-1][:2, 3] - X_WK[:2, 3])) < 0.02
    # Still before the motion starts, moving between start and end, still after.
    assert np.allclose(X_WM[step["motion_start_frame"] - 1], X_WM[0], atol=2e-3)
    assert X_WM[(step["motion_start_frame"] + step["motion_end_frame"]) // 2][2, 3] > 0.05
    assert np.allclose(X_WM[step["motion_end_frame"]], X_WM[-1], atol=1e-3)

    # Where the hand is out of view, the mug's centre projects onto blue mug
    # pixels at the mug's depth.
    X_WC = cam.X_WC
    for i in (0, demo.num_frames - 1):
        centre = X_WM[i][:3, :3] @ [0, 0, 0.045] + X_WM[i][:3, 3]
        u, v, z = _project(cam, X_WC, centre)
        r, g, b = demo.rgb(i)[v, u].astype(int)
        assert b > r + 15 and b > g, (setting, i, (r, g, b))
        # The body or the handle (which may point at the camera) is hit first.
        assert -0.058 - 0.01 < demo.depth(i)[v, u] - z < 0.005
    # While held, something (mug or hand) stands at the mug's place: the depth
    # is not that of the table behind it.
    for i in range(step["motion_start_frame"] + 5, step["motion_end_frame"], 10):
        centre = X_WM[i][:3, :3] @ [0, 0, 0.045] + X_WM[i][:3, 3]
        u, v, z = _project(cam, X_WC, centre)
        if 0 <= u < 640 and 0 <= v < 480:
            assert 0 < demo.depth(i)[v, u] < z + 0.05


def test_settings_look_clearly_different(demos):
    means = {s: open_demo(demos[s]).rgb(0).reshape(-1, 3).mean(axis=0) for s in SETTINGS}
    for a in SETTINGS:
        for b in SETTINGS:
            if a < b:
                assert np.linalg.norm(means[a] - means[b]) > 25, (a, b, means[a], means[b])
    cams = {s: open_demo(demos[s]).camera.X_WC for s in SETTINGS}
    heights = sorted(cams[s][2, 3] for s in SETTINGS)
    assert heights[1] - heights[0] > 0.03 and heights[2] - heights[1] > 0.03


def _bearing_and_elevation(X_WC, centre):
    d = X_WC[:3, 3] - centre
    return np.degrees(np.arctan2(d[1], d[0])), np.degrees(np.arctan2(d[2], np.hypot(d[0], d[1])))


def test_demo_camera_is_not_the_robot_camera(demos):
    scenario = load_scenario("mug_on_coaster")
    X_WC_robot = scenario.cameras["camera0"].X_PB.GetDeterministicValue().GetAsMatrix4()
    robot = _bearing_and_elevation(X_WC_robot, np.array([0.5, 0.0, 0.0]))
    for s in SETTINGS:
        demo = open_demo(demos[s])
        centre = np.array(demo.gt["objects"]["mug"]["X_WO"][0]).reshape(4, 4)[:3, 3]
        bearing, elevation = _bearing_and_elevation(demo.camera.X_WC, centre)
        assert abs(bearing - robot[0]) > 15 or abs(elevation - robot[1]) > 10, (s, bearing, elevation, robot)


def test_hand_closes_visibly_and_occludes_the_mug():
    plan = plan_demo(DemoSpec(setting="kitchen", seed=0))
    step = plan.steps[0]
    tips = plan.fingertips_W
    spread = lambda i: np.linalg.norm(tips[i, 0] - tips[i, 1:].mean(axis=0))  # noqa: E731
    before = step["grasp_frame"] - 12
    assert spread(step["grasp_frame"]) < 0.7 * spread(before)
    assert spread(step["release_frame"] + 9) > 1.3 * spread(step["grasp_frame"])

    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as tex:
        scene = DemoScene(plan.setting, plan.objects, plan.hand, plan.scene_rng, Path(tex),
                          plan.layout, plan.X_WC)
        i = (step["motion_start_frame"] + step["motion_end_frame"]) // 2
        objects = {n: plan.object_poses[n][i] for n in plan.objects}
        radius = plan.objects["mug"].grasp_radius
        mug = scene.label_of("mug")
        scene.set_poses(objects, plan.hand.segment_poses(plan.hand_poses[i], plan.closures[i], radius))
        with_hand = (scene.render_labels(plan.X_WC) == mug).sum()
        far = RigidTransform([0.0, 0.0, -5.0])
        scene.set_poses(objects, plan.hand.segment_poses(far, 0.0, radius))
        without_hand = (scene.render_labels(plan.X_WC) == mug).sum()
    assert without_hand > 500
    assert with_hand < 0.9 * without_hand  # the hand hides part of the mug


def test_plan_is_deterministic_and_instances_vary():
    a = plan_demo(DemoSpec(setting="office", seed=3))
    b = plan_demo(DemoSpec(setting="office", seed=3))
    assert json.dumps(a.gt_json({})) == json.dumps(b.gt_json({}))
    c = plan_demo(DemoSpec(setting="office", seed=4))
    assert json.dumps(a.gt_json({})) != json.dumps(c.gt_json({}))
    novel = [plan_demo(DemoSpec(seed=s, novel_instance=True)).objects["mug"] for s in range(4)]
    assert any(m.description != "blue mug" for m in novel)
    assert len({round(m.grasp_radius, 4) for m in novel}) > 1


def test_depth_noise_is_realistic():
    rng = np.random.default_rng(0)
    depth = np.full((120, 160), 1.0, np.float32)
    depth[:, 80:] = 2.0
    depth[:10, :10] = np.inf
    noisy = add_depth_noise(depth, rng)
    assert (noisy[:10, :10] == 0).all()
    near = noisy[20:, 20:70][noisy[20:, 20:70] > 0]
    far = noisy[20:, 90:150][noisy[20:, 90:150] > 0]
    # The D435's typical 0.0036 z^2 (m; sensors.depth_sigma), in 1 mm steps.
    assert 0.0028 < near.std() < 0.0045 and 0.011 < far.std() < 0.018
    assert (noisy[:, 79:81] == 0).mean() > 0.3  # readings lost at the depth edge


def test_cli_synth_refuses_existing_output(tmp_path):
    (tmp_path / "demo").mkdir()
    proc = subprocess.run([sys.executable, "-m", "orion_drake.demo", "synth", "--out",
                           str(tmp_path / "demo")], capture_output=True, text=True)
    assert proc.returncode == 2 and "already exists" in proc.stderr and "Traceback" not in proc.stderr
