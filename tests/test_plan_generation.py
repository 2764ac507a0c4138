"""Plan generation (Algorithm 1): accuracy on a synthesized demo against its
ground truth, the plan file, the CLI, bad input, real videos."""

import dataclasses as dc
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from orion_drake.errors import OrionError
from orion_drake.oog import load_plan, save_plan
from orion_drake.planning.build_plan import DetectedObjects, PlanConfig, PlanStages, build_plan
from orion_drake.planning.keyframes import motion_keyframes, velocity_signal
from orion_drake.planning.scoring import score_plan
from orion_drake.perception.tracking import DenseFlowTracker, LucasKanadeTracker
from orion_drake.video import CameraInfo, DemoWriter, open_demo

REAL = Path(__file__).resolve().parents[2] / "shared" / "real_videos"
BOXES = json.loads((Path(__file__).parent / "data" / "real_video_boxes.json").read_text())


@pytest.fixture(scope="module")
def kitchen_plan(demos):
    return build_plan(demos["kitchen"], PlanConfig())


def test_plan_matches_ground_truth(kitchen_plan):
    plan, art = kitchen_plan
    score = score_plan(plan, art)
    assert all(e <= 5 for e in score.event_errors), (plan.keyframes, art.demo.gt["steps"])
    assert score.extra_keyframes <= 1
    assert score.steps_correct, (plan.summary_json(), score.object_map)
    assert score.median_keypoint_error_m < 0.01
    # Distractors (the kitchen's bottle and cutting board) are left out.
    assert sorted(score.object_map.values()) == ["coaster", "mug"]
    assert len(plan.object_ids) == 2


def test_oogs_hold_the_paper_nodes(kitchen_plan):
    plan, art = kitchen_plan
    start, end = plan.oogs[0], plan.oogs[-1]
    target, reference = plan.steps[0].target, plan.steps[0].reference
    # Contact: the target touches the reference only at the end.
    assert (min(target, reference), max(target, reference)) in end.object_contacts
    assert not start.object_contacts
    # Grasp node from the video: the hand holds the target while it moves.
    for g in (start, end):
        assert g.grasp.closed and g.grasp.object_id == target
        assert np.linalg.norm(g.grasp.contact_W - g.object(target).points_W.mean(axis=0)) < 0.12
    assert plan.steps[0].grip == "closed"
    # Table-aligned frame: objects stand on z = 0, z up.
    for node in start.objects:
        assert -0.01 < np.percentile(node.points_W[:, 2], 2) < 0.015
    coaster = end.object(reference).points_W
    mug = end.object(target).points_W
    assert np.percentile(mug[:, 2], 5) > np.percentile(coaster[:, 2], 50) - 0.005
    # Point nodes: trajectories from keyframe to keyframe, with visibility.
    pn = start.point_node(target)
    assert pn.trajectory_W.shape == (end.frame - start.frame + 1, 40, 3)
    assert pn.visible.shape == pn.trajectory_W.shape[:2] and pn.visible.any()
    np.testing.assert_allclose(pn.trajectory_W[-1], end.point_node(target).keypoints_W)
    # Names from meta.json.
    assert start.object(target).name == "mug" and start.object(reference).name == "coaster"


def test_point_nodes_hold_the_targets_6dof_motion(kitchen_plan):
    """The point node's pose trajectory (the paper's 6-DoF point node) is
    the target's motion in the table frame: it starts at the identity, moves
    the keyframe's keypoints along their trajectory, and ends where the
    truth (gt.json) moved the mug, to within 1.5 cm and 10 degrees."""
    plan, art = kitchen_plan
    step = plan.steps[0]
    start = plan.oogs[0]
    pn = start.point_node(step.target)
    X = pn.poses_W
    assert X.shape == (len(pn.trajectory_W), 4, 4)
    np.testing.assert_allclose(X[0], np.eye(4), atol=1e-9)
    moved = pn.keypoints_W @ np.swapaxes(X[:, :3, :3], 1, 2) + X[:, None, :3, 3]
    assert np.median(np.linalg.norm(moved - pn.trajectory_W, axis=2)) < 0.005
    # Both motions in the camera frame (the plan's table frame is its own estimate).
    gt = np.asarray(art.demo.gt["objects"]["mug"]["X_WO"], float).reshape(-1, 4, 4)
    X_WC_true = np.asarray(art.demo.camera.X_WC, float).reshape(4, 4)
    truth_C = np.linalg.inv(X_WC_true) @ gt[step.end_frame] @ np.linalg.inv(gt[step.start_frame]) \
        @ X_WC_true
    plan_C = np.linalg.inv(plan.X_WC) @ X[-1] @ plan.X_WC
    c = np.linalg.inv(plan.X_WC)[:3, :3] @ pn.keypoints_W.mean(axis=0) + np.linalg.inv(plan.X_WC)[:3, 3]
    end_error = np.linalg.norm((plan_C[:3, :3] @ c + plan_C[:3, 3]) - (truth_C[:3, :3] @ c + truth_C[:3, 3]))
    assert end_error < 0.015, end_error
    turn = np.degrees(np.arccos(np.clip((np.trace(truth_C[:3, :3].T @ plan_C[:3, :3]) - 1) / 2, -1, 1)))
    assert turn < 10.0, turn


def test_plan_file_round_trip(kitchen_plan, tmp_path):
    plan, _ = kitchen_plan
    save_plan(plan, tmp_path / "plan")
    again = load_plan(tmp_path / "plan")
    assert again.summary_json() == plan.summary_json()
    assert again.steps == plan.steps and again.notes == plan.notes
    for a, b in zip(plan.oogs, again.oogs):
        assert a.frame == b.frame and a.object_contacts == b.object_contacts
        assert a.hand_contacts == b.hand_contacts and a.grasp.closed == b.grasp.closed
        np.testing.assert_array_equal(a.grasp.contact_W, b.grasp.contact_W)
        for na, nb in zip(a.objects, b.objects):
            assert (na.id, na.name, na.description) == (nb.id, nb.name, nb.description)
            np.testing.assert_array_equal(na.points_W, nb.points_W)
            np.testing.assert_array_equal(na.colors, nb.colors)
        for pa, pb in zip(a.points, b.points):
            np.testing.assert_array_equal(pa.trajectory_W, pb.trajectory_W)
            np.testing.assert_array_equal(pa.visible, pb.visible)
            np.testing.assert_array_equal(pa.uv, pb.uv)
            np.testing.assert_array_equal(pa.poses_W, pb.poses_W)
    np.testing.assert_array_equal(again.X_WC, plan.X_WC)
    with np.load(tmp_path / "plan" / "arrays.npz", allow_pickle=False) as npz:
        assert all(npz[k].dtype != object for k in npz.files)


def test_plan_is_deterministic(demos, kitchen_plan):
    plan, _ = kitchen_plan
    again, _ = build_plan(demos["kitchen"], PlanConfig())
    assert json.dumps(again.summary_json()) == json.dumps(plan.summary_json())
    np.testing.assert_array_equal(again.oogs[0].points[0].trajectory_W,
                                  plan.oogs[0].points[0].trajectory_W)


def test_a_swapped_stage_runs_in_place_of_the_default(demos):
    """build_plan runs the stages it is given: a replaced tracking stage gets
    what the default objects stage found."""
    found = {}

    def tracking(ctx, objects):
        found["objects"] = objects
        raise OrionError("the replaced tracking stage ran")

    stages = dc.replace(PlanStages(), tracking=tracking)
    with pytest.raises(OrionError, match="the replaced tracking stage ran"):
        build_plan(demos["kitchen"], PlanConfig(), stages=stages)
    objects = found["objects"]
    assert isinstance(objects, DetectedObjects) and objects.plane is not None
    assert len(objects.proposals) >= 2 and len(objects.surfaces_C) == len(objects.proposals)


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "orion_drake.plan", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd)


def test_cli_plan_show_and_summary(demos, tmp_path):
    proc = _cli(demos["office"], "--out", tmp_path / "plan", "--json", tmp_path / "s.json",
                "--no-progress", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["format"] == "orion-plan-summary/1"
    assert summary["frames"] == open_demo(demos["office"]).num_frames
    assert len(summary["steps"]) == 1 and summary["steps"][0]["grip"] == "closed"
    step = summary["steps"][0]
    assert {o["id"] for o in summary["objects"]} == {step["target"], step["reference"]}
    assert all(len(o["p_C"]) == 3 for o in summary["objects"])
    for name in ("plan.json", "arrays.npz", "velocity.png", "keyframe_00.png", "keyframe_01.png"):
        assert (tmp_path / "plan" / name).is_file()
    assert cv2.imread(str(tmp_path / "plan" / "keyframe_01.png")).shape == (480, 640, 3)
    shown = _cli("show", tmp_path / "plan", cwd=tmp_path)
    assert shown.returncode == 0 and "step 0" in shown.stdout and "grip closed" in shown.stdout


# --- bad input -------------------------------------------------------------

def _copy_frames(src, dst, frames, depth_edit=None, keep_depth=True):
    demo = open_demo(src)
    camera = demo.camera if keep_depth else CameraInfo(**{**demo.camera.__dict__, "depth_scale": None})
    with DemoWriter(dst, camera, with_depth=keep_depth) as w:
        for i in frames:
            d = demo.depth(i)
            if depth_edit is not None:
                d = depth_edit(i, d)
            w.add_frame(demo.rgb(i), d if keep_depth else None)
    return dst


@pytest.mark.parametrize("case", ["still", "one_frame", "rgb_no_boxes", "no_depth_on_objects"])
def test_bad_videos_give_one_clear_error(demos, tmp_path, case):
    src = demos["kitchen"]
    if case == "still":  # Nothing moves: the first frame, over and over.
        path = _copy_frames(src, tmp_path / case, [0] * 40)
        needle = "nothing moves"
    elif case == "one_frame":
        path = _copy_frames(src, tmp_path / case, [0])
        needle = "1 frame"
    elif case == "rgb_no_boxes":
        path = _copy_frames(src, tmp_path / case, range(30), keep_depth=False)
        needle = "boxes"
    else:  # No depth readings anywhere above the table.
        plane_depth = open_demo(src).depth(0)

        def flatten(i, d):
            d = d.copy()
            d[d < np.percentile(plane_depth[plane_depth > 0], 60)] = 0.0
            return d

        path = _copy_frames(src, tmp_path / case, range(0, 160, 2), depth_edit=flatten)
        needle = None  # The plane or the objects: either is named in the message.
    with pytest.raises(OrionError):
        build_plan(path, PlanConfig())
    proc = _cli(path, "--out", tmp_path / "plan_out", "--no-progress", cwd=tmp_path)
    assert proc.returncode == 2, proc.stdout
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert str(path) in proc.stderr
    if needle is not None:
        assert needle in proc.stderr
    assert not (tmp_path / "plan_out").exists()


def test_unknown_depth_estimator_is_one_error_and_writes_nothing(demos, tmp_path):
    proc = _cli(demos["kitchen"], "--out", tmp_path / "p", "--depth-estimator", "nope",
                "--no-progress", cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "unknown depth estimator 'nope'" in proc.stderr
    assert not (tmp_path / "p").exists()


def test_bad_boxes_file(demos, tmp_path):
    (tmp_path / "boxes.json").write_text('{"objects": [{"box": [10, 10, 5]}]}')
    proc = _cli(demos["kitchen"], "--out", tmp_path / "p", "--boxes", tmp_path / "boxes.json",
                cwd=tmp_path)
    assert proc.returncode == 2 and "boxes.json" in proc.stderr and "Traceback" not in proc.stderr


# --- parts -------------------------------------------------------------------

class _FakeDemo:
    """A textured square moving right 2 px per frame over a textured background."""

    def __init__(self, frames=20):
        rng = np.random.default_rng(1)
        self.background = (rng.random((120, 200, 3)) * 255).astype(np.uint8)
        self.patch = cv2.GaussianBlur((rng.random((50, 50, 3)) * 255).astype(np.uint8), (3, 3), 0)
        self.num_frames = frames
        self.has_depth = False

    def frame(self, t):
        img = cv2.GaussianBlur(self.background, (5, 5), 0).copy()
        x = 40 + 2 * t
        img[35:85, x:x + 50] = self.patch
        return img

    def frames(self):
        for t in range(self.num_frames):
            yield t, self.frame(t), None


@pytest.mark.parametrize("tracker", [LucasKanadeTracker, DenseFlowTracker])
def test_trackers_follow_a_moving_patch(tracker):
    demo = _FakeDemo()
    uv0 = np.array([[62.0, 58.0], [68.0, 62.0], [64.0, 66.0], [70.0, 56.0]], np.float32)
    tracks = tracker().track(demo, uv0, np.zeros(4, int), np.eye(3))
    truth = uv0[None] + np.stack([2.0 * np.arange(demo.num_frames), np.zeros(demo.num_frames)], 1)[:, None]
    err = np.linalg.norm(tracks.uv - truth, axis=2)
    assert np.median(err) < 0.6 and err[-1].max() < 2.0
    assert tracks.visible[1:].mean() > 0.5


def test_keyframes_at_motion_start_and_end():
    T = 100
    positions = np.zeros((T, 10, 3))
    for t in range(T):
        s = np.clip((t - 30) / 30, 0, 1)
        s = s ** 3 * (10 - 15 * s + 6 * s ** 2)
        positions[t, :, 0] = 0.2 * s
    signal = velocity_signal(positions, np.zeros(10, int), 30.0)
    from orion_drake.planning.keyframes import detect_keyframes

    keyframes = motion_keyframes(signal, detect_keyframes(signal))
    assert len(keyframes) == 2
    assert abs(keyframes[0] - 30) <= 3 and abs(keyframes[1] - 60) <= 3


def test_a_motion_ends_before_the_small_shake_of_the_release():
    """A carry (frames 30-60) and, ten frames after it stops, a shake of 3 %
    of its travel (the hand letting go): with ``jitter_share`` the end is
    the carry's, without it the shake's."""
    T = 100
    signal = np.zeros((T, 1))
    t = np.arange(T)
    signal[:, 0] = np.where((t >= 30) & (t < 60), np.sin(np.pi * (t - 30) / 30), 0.0)
    travel = signal[:, 0].sum()
    signal[66:69, 0] = 0.03 * travel / 3
    from orion_drake.planning.keyframes import detect_keyframes

    cps = detect_keyframes(signal)
    shaken = motion_keyframes(signal, cps)
    kept = motion_keyframes(signal, cps, jitter_share=0.05)
    assert abs(kept[-1] - 60) <= 3, kept
    assert shaken[-1] >= 66, shaken
    assert abs(kept[0] - 30) <= 3


# --- real videos (tracking-only mode, given first-frame boxes) ----------------

@pytest.mark.skipif(not (REAL / "place_mug.mp4").is_file(), reason="../shared/real_videos not present")
def test_real_place_mug_video(tmp_path):
    from orion_drake.importers import import_mp4
    from orion_drake.plan import load_boxes

    demo_dir = import_mp4(REAL / "place_mug.mp4", tmp_path / "demo")
    (tmp_path / "boxes.json").write_text(json.dumps(BOXES["place_mug.mp4"]))
    plan, art = build_plan(demo_dir, PlanConfig(boxes=load_boxes(tmp_path / "boxes.json")))
    # The hand grasps about frame 20 and lets go about frame 75 (contact sheet).
    assert 12 <= plan.keyframes[0] <= 35 and 50 <= plan.keyframes[-1] <= 90, plan.keyframes
    step = plan.steps[0]
    names = {n.id: n.name for n in plan.oogs[0].objects}
    assert names[step.target] == "mug" and names[step.reference] == "coaster"
    # The hand (its landmarks where MediaPipe is installed) holds the mug
    # at the grasp keyframe.
    grasp = plan.oogs[0].grasp
    assert grasp.closed and names[grasp.object_id] == "mug", grasp
    # The mug's keypoints stay on the mug: at the end they sit over the coaster.
    end = plan.oogs[-1].point_node(step.target).uv[0]
    u, v = np.median(end, axis=0)
    assert 120 <= u <= 270 and 220 <= v <= 340, (u, v)
    # Metric 3D without depth: the table from the coaster's ellipse; the
    # mug let go standing on the coaster, within 3.5 cm of its middle.
    from orion_drake.oog import check_plan_for_policy
    from orion_drake.policy.pose_warping import footprint_centre

    assert plan.lift is not None and "coaster" in plan.lift.normal_source, plan.lift
    assert 0.2 < plan.lift.camera_height < 1.0
    check_plan_for_policy(plan, "place_mug")
    assert step.release
    g = plan.oogs[-1]
    mug, coaster = g.object(step.target).points_W, g.object(step.reference).points_W
    offset = np.linalg.norm(footprint_centre(mug)[:2] - footprint_centre(coaster)[:2])
    assert offset < 0.035, offset
    assert abs(np.percentile(mug[:, 2], 2) - np.percentile(coaster[:, 2], 98)) < 0.01


@pytest.mark.skipif(not (REAL / "llama.mp4").is_file(), reason="../shared/real_videos not present")
def test_real_llama_video(tmp_path):
    from orion_drake.importers import import_mp4
    from orion_drake.plan import load_boxes

    demo_dir = import_mp4(REAL / "llama.mp4", tmp_path / "demo")
    (tmp_path / "boxes.json").write_text(json.dumps(BOXES["llama.mp4"]))
    plan, _ = build_plan(demo_dir, PlanConfig(boxes=load_boxes(tmp_path / "boxes.json")))
    names = {n.id: n.description for n in plan.oogs[0].objects}
    assert names[plan.steps[0].target] == "succulents"
    assert names[plan.steps[0].reference] == "llama vase"
    assert 15 <= plan.keyframes[0] <= 45 and 75 <= plan.keyframes[-1] <= 110, plan.keyframes
    # No disc on the table: the assumed pitch, said so; the pot ends set
    # into the vase (its bottom below the vase's top, over it).
    from orion_drake.policy.placement import ends_inside

    assert plan.lift is not None and "assumed" in plan.lift.normal_source
    assert ends_inside(plan, plan.steps[0], len(plan.oogs) - 1, 0.02)


@pytest.mark.slow
@pytest.mark.skipif(not (REAL / "breakfast.mp4").is_file(), reason="../shared/real_videos not present")
def test_real_breakfast_video_has_its_three_steps(tmp_path):
    """The mug onto the coaster, the cheese box onto the plate, the can onto
    the plate: exactly these three steps, each with its target and reference."""
    from orion_drake.importers import import_mp4
    from orion_drake.plan import load_boxes

    demo_dir = import_mp4(REAL / "breakfast.mp4", tmp_path / "demo")
    (tmp_path / "boxes.json").write_text(json.dumps(BOXES["breakfast.mp4"]))
    plan, _ = build_plan(demo_dir, PlanConfig(boxes=load_boxes(tmp_path / "boxes.json")))
    names = {n.id: n.description for n in plan.oogs[0].objects}
    steps = [(names[s.target], names.get(s.reference), s.grip) for s in plan.steps]
    assert steps == [("mug", "coaster", "closed"), ("cheese box", "plate", "closed"),
                     ("can", "plate", "closed")], steps


def test_object_leaving_the_view_is_noted(tmp_path):
    """A documented degraded result: the plan is made, and says so."""
    rng = np.random.default_rng(2)
    background = cv2.GaussianBlur((rng.random((240, 320, 3)) * 255).astype(np.uint8), (5, 5), 0)
    patch = cv2.resize((rng.random((8, 8, 3)) * 255).astype(np.uint8), (50, 50),
                       interpolation=cv2.INTER_CUBIC)
    still = cv2.resize((rng.random((6, 6, 3)) * 255).astype(np.uint8), (40, 40),
                       interpolation=cv2.INTER_CUBIC)
    camera = CameraInfo(width=320, height=240, fx=300.0, fy=300.0, cx=159.5, cy=119.5, fps=30.0)
    with DemoWriter(tmp_path / "demo", camera, with_depth=False) as w:
        for t in range(60):
            img = background.copy()
            img[150:190, 30:70] = still
            x = 120 + max(0, t - 10) * 5
            if x < 320:
                img[60:110, x:min(320, x + 50)] = patch[:, :min(50, 320 - x)]
            w.add_frame(img)
    boxes = [("block", (120, 60, 170, 110)), ("pad", (30, 150, 70, 190))]
    plan, _ = build_plan(tmp_path / "demo", PlanConfig(boxes=boxes))
    assert any("leaves the view" in note for note in plan.notes), plan.notes
    assert plan.steps and plan.oogs[0].object(plan.steps[0].target).description == "block"
    assert 8 <= plan.keyframes[0] <= 14


def test_oracle_ablation_names_objects_from_ground_truth(demos):
    plan, art = build_plan(demos["office"], PlanConfig(objects="oracle"))
    names = {n.id: n.name for n in plan.oogs[0].objects}
    assert names[plan.steps[0].target] == "mug" and names[plan.steps[0].reference] == "coaster"
    assert score_plan(plan, art).keyframes_ok


def test_upright_undoes_a_tilt_and_keeps_the_yaw():
    """Re-localisation's upright hypothesis: a tracked motion that tipped an
    object over (hidden in the hand) is turned back to its yaw alone, about
    the object's centre."""
    from pydrake.math import RigidTransform, RollPitchYaw

    from orion_drake.planning.build_plan import _upright

    X_WC = RigidTransform(RollPitchYaw(-2.2, 0.1, 0.4), [0.1, -0.6, 0.5]).GetAsMatrix4()
    X_W = RigidTransform(RollPitchYaw(1.2, 0.3, 0.7), [0.0, 0.0, 0.0]).GetAsMatrix4()
    X_C0C = np.linalg.inv(X_WC) @ X_W @ X_WC      # the same motion in the camera frame
    centre = np.array([0.05, 0.1, 0.8])
    F = _upright(X_C0C, centre, X_WC)
    R_W = X_WC[:3, :3] @ (F @ X_C0C)[:3, :3] @ X_WC[:3, :3].T
    np.testing.assert_allclose(R_W[:, 2], [0.0, 0.0, 1.0], atol=1e-9)   # upright
    x = R_W @ [1.0, 0.0, 0.0]
    yaw = np.arctan2(X_W[1, 0], X_W[0, 0])
    assert abs(np.angle(np.exp(1j * (np.arctan2(x[1], x[0]) - yaw)))) < 1e-9
    np.testing.assert_allclose(F[:3, :3] @ centre + F[:3, 3], centre, atol=1e-12)


def test_an_objects_own_skin_like_colour_is_not_the_hand():
    """An orange part in shade passes the skin test; where it has moved to,
    its colour is the object's, not the hand's: the hand's own skin (learnt
    from pixels that are mostly the hand) stays the hand's."""
    from orion_drake.perception.hands import ObjectColours, skin_mask

    orange, skin = (80, 50, 15), (167, 123, 96)
    frame0 = np.full((60, 80, 3), 120, np.uint8)
    frame0[10:30, 10:20] = orange
    assert skin_mask(frame0)[15, 15] and skin_mask(np.uint8([[skin]]))[0, 0]
    mask0 = np.zeros((60, 80), bool)
    mask0[10:30, 10:20] = True
    later = np.full((60, 80, 3), 120, np.uint8)
    later[30:50, 50:60] = orange  # The part, moved.
    later[5:25, 40:70] = skin  # The hand.
    # Mostly hand pixels, some of the moved part's among them.
    hand_colours = np.vstack([np.tile(skin, (900, 1)), np.tile(orange, (100, 1))]).astype(np.uint8)
    own = ObjectColours.from_frame(frame0, [mask0], hand_colours)
    m = own.mask(later)
    assert m[30:50, 50:60].all() and not m[5:25, 40:70].any()
    # A hand the part's colour: ambiguous, left to the hand (no filter).
    same = ObjectColours.from_frame(frame0, [mask0], np.tile(orange, (500, 1)).astype(np.uint8))
    assert not same.mask(later).any()


def test_meta_words_name_objects_by_their_roles_in_the_sentence():
    """rearrange_mug_box's meta.json: a white box and a white plate, which
    colour cannot tell apart; the sentence says which is put on which."""
    from orion_drake.planning.build_plan import _assign_descriptions

    objects = ["blue mug", "cork coaster", "white cream cheese box", "white plate"]
    sentence = ("A person puts the blue mug on the cork coaster, then the white cream "
                "cheese box on the white plate.")
    # Plan ids 0-3: the mug, the coaster, the box, the plate (a whiter plate).
    colours = {0: np.array([0.2, 0.3, 0.7]), 1: np.array([0.75, 0.55, 0.35]),
               2: np.array([0.85, 0.85, 0.8]), 3: np.array([0.95, 0.95, 0.95])}
    steps = [(0, 1), (2, 3)]
    names = _assign_descriptions(objects, colours, [0, 1, 2, 3], sentence, steps)
    assert names == {0: "blue mug", 1: "cork coaster", 2: "white cream cheese box",
                     3: "white plate"}
    # Colour alone takes the whiter plate for the first white word.
    assert _assign_descriptions(objects, colours, [0, 1, 2, 3])[3] == "white cream cheese box"
    # Short names in the sentence ("the mug") name the description holding them;
    # a sentence telling another number of steps than the plan's is not used.
    assert _assign_descriptions(["blue mug", "cork coaster"], {0: colours[1], 1: colours[0]},
                                [0, 1], "A person puts the mug on the coaster.",
                                [(0, 1)]) == {0: "blue mug", 1: "cork coaster"}
    assert _assign_descriptions(["blue mug", "cork coaster"], {0: colours[1], 1: colours[0]},
                                [0, 1], "A person puts the mug on the coaster.",
                                [(0, 1), (1, 0)]) == {1: "blue mug", 0: "cork coaster"}
