"""RGB-only metric 3D (planning.monocular): cylinders from masks, the
scale's cues, 6-DoF motion from tracked pixels, setting down on the support.
The cameras and objects here are made in Python with known truth."""

import cv2
import numpy as np
import pytest

from orion_drake.geometry import project
from orion_drake.planning.monocular import (
    CylinderProxy,
    MonocularConfig,
    assumed_normal,
    base_ring,
    combine_log_scales,
    cylinder_surface,
    fit_cylinder,
    plane_frame,
    points_on_cylinder,
    register_size_prior,
    settle_on_support,
    size_prior,
    solve_motion,
    table_normal,
)

K = np.array([[600.0, 0.0, 320.0], [0.0, 600.0, 240.0], [0.0, 0.0, 1.0]])


def camera_looking_down(pitch_deg: float = 40.0, height: float = 0.5) -> np.ndarray:
    """(4, 4) X_WC: a camera ``height`` m above the table, no roll, looking
    ``pitch_deg`` below the horizontal along +y of W."""
    a = np.radians(pitch_deg)
    forward = np.array([0.0, np.cos(a), -np.sin(a)])
    right = np.array([1.0, 0.0, 0.0])
    down = np.cross(forward, right)
    X = np.eye(4)
    X[:3, :3] = np.column_stack([right, down, forward])
    X[:3, 3] = [0.0, -height / np.tan(a), height]
    return X


def silhouette(proxy: CylinderProxy, X_WC: np.ndarray, shape=(480, 640)) -> np.ndarray:
    """(H, W) bool image of a solid cylinder (its convex outline)."""
    theta = np.linspace(0, 2 * np.pi, 200)
    ring = np.column_stack([np.cos(theta), np.sin(theta)]) * proxy.radius + proxy.centre_W[:2]
    pts_W = np.vstack([np.column_stack([ring, np.zeros(200)]),
                       np.column_stack([ring, np.full(200, proxy.height)])])
    X_CW = np.linalg.inv(X_WC)
    uv = project(pts_W @ X_CW[:3, :3].T + X_CW[:3, 3], K)
    mask = np.zeros(shape, np.uint8)
    cv2.fillConvexPoly(mask, cv2.convexHull(uv.astype(np.int32)), 1)
    return mask > 0


@pytest.mark.parametrize("height", [0.10, 0.006])
def test_a_cylinder_is_recovered_from_its_silhouette(height):
    """A mug-like and a coaster-like cylinder: centre within 6 mm, radius
    within 10 %, height within 15 % (or 5 mm)."""
    X_WC = camera_looking_down()
    truth = CylinderProxy(np.array([0.05, 0.02, 0.0]), 0.045, height)
    fit = fit_cylinder(silhouette(truth, X_WC), K, X_WC)
    assert np.linalg.norm(fit.centre_W[:2] - truth.centre_W[:2]) < 0.006, fit
    assert abs(fit.radius - truth.radius) < 0.1 * truth.radius, fit
    assert abs(fit.height - height) < max(0.15 * height, 0.005), fit


def test_rays_meet_the_cylinder_where_it_is():
    """Pixels of a cylinder's surface points go back to those points."""
    X_WC = camera_looking_down()
    proxy = CylinderProxy(np.array([0.0, 0.1, 0.0]), 0.04, 0.09)
    surface = cylinder_surface(proxy, X_WC[:3, 3], 400)
    X_CW = np.linalg.inv(X_WC)
    uv = project(surface @ X_CW[:3, :3].T + X_CW[:3, 3], K)
    back = points_on_cylinder(uv, proxy, K, X_WC)
    assert np.median(np.linalg.norm(back - surface, axis=1)) < 1e-3


def test_the_table_normal_comes_from_a_disc_else_from_the_assumed_pitch():
    X_WC = camera_looking_down(50.0)
    true_up_C = np.linalg.inv(X_WC)[:3, :3] @ [0.0, 0.0, 1.0]
    disc = silhouette(CylinderProxy(np.array([0.0, 0.0, 0.0]), 0.06, 0.001), X_WC)
    box = np.zeros_like(disc)
    box[100:200, 100:160] = True
    config = MonocularConfig()
    n, source, sigma = table_normal([box, disc], ["box", "coaster"], K, config)
    assert np.degrees(np.arccos(n @ true_up_C)) < 2.0 and "coaster" in source
    n, source, sigma = table_normal([box], ["box"], K, config)
    assert np.allclose(n, assumed_normal(config.assumed_pitch_deg)) and "assumed" in source
    assert sigma == config.assumed_pitch_sigma_deg
    # The assumed normal is the true one for a camera at that pitch.
    assert np.allclose(assumed_normal(50.0), true_up_C)


def test_size_priors_by_noun_and_log_scale_combination():
    assert size_prior("succulent_pot") is size_prior("pot")
    assert size_prior("llama vase") is size_prior("vase")
    assert size_prior("spaceship") is None and size_prior(None) is None
    register_size_prior("spaceship", 0.2, 0.3)
    assert size_prior("toy spaceship").width == 0.3
    with pytest.raises(ValueError):
        register_size_prior("x", -1.0, 0.1)
    s, sigma = combine_log_scales([(1.0, 0.1), (1.21, 0.1)])
    assert s == pytest.approx(1.1, rel=1e-6) and sigma >= 0.09
    s, sigma = combine_log_scales([(2.0, 0.05), (1.0, 0.5)])  # The sharper cue wins.
    assert 1.9 < s < 2.0


def _tracked(model_W: np.ndarray, poses_W: list[np.ndarray], X_WC: np.ndarray):
    """Pixels (T, N, 2) of the model points (W) moved by each pose (W)."""
    X_CW = np.linalg.inv(X_WC)
    uv = []
    for X in poses_W:
        p_W = model_W @ X[:3, :3].T + X[:3, 3]
        uv.append(project(p_W @ X_CW[:3, :3].T + X_CW[:3, 3], K))
    return np.array(uv)


def _pose(yaw=0.0, tilt=0.0, t=(0.0, 0.0, 0.0), about=np.zeros(3)) -> np.ndarray:
    R = cv2.Rodrigues(np.array([0.0, 0.0, yaw]))[0] @ cv2.Rodrigues(np.array([tilt, 0.0, 0.0]))[0]
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = R, about + np.asarray(t) - R @ about
    return X


@pytest.mark.parametrize("with_base", [False, True])
@pytest.mark.parametrize("tilt_deg", [0.0, 60.0])
def test_motion_from_tracked_pixels(tilt_deg, with_base):
    """A lift-carry-place (turning about the vertical) and a pour (lifted,
    then tilted 60 deg) seen only as pixels of keypoints on the object: the
    end pose within 1.5 cm and 6 deg; the carry stays upright. Keeping the
    base out of the table (and a standing object untilted) changes nothing
    where the motion stays above it."""
    X_WC = camera_looking_down()
    proxy = CylinderProxy(np.array([0.0, 0.0, 0.0]), 0.04, 0.10)
    model_W = cylinder_surface(proxy, X_WC[:3, 3], 300)[::6]
    centre = np.array([0.0, 0.0, 0.05])
    T = 40
    s = np.linspace(0, 1, T)
    if tilt_deg == 0:
        poses = [_pose(0.5 * a, 0.0, (0.15 * a, 0.05 * a, 0.08 * np.sin(np.pi * a)), centre) for a in s]
    else:  # Lifted 5 cm first, then tilted while it goes on rising and moving.
        up = np.clip(s / 0.25, 0, 1)
        b = np.clip((s - 0.25) / 0.75, 0, 1)
        poses = [_pose(0.5 * a, np.radians(tilt_deg) * c, (0.1 * c, 0.0, 0.05 * u + 0.05 * c), centre)
                 for a, u, c in zip(s, up, b)]
    uv = _tracked(model_W, poses, X_WC)
    X_CW = np.linalg.inv(X_WC)
    model_C = model_W @ X_CW[:3, :3].T + X_CW[:3, 3]
    base = (base_ring(proxy) @ X_CW[:3, :3].T + X_CW[:3, 3], X_CW[:3, 3]) if with_base else None
    motion_C = solve_motion(model_C, uv, np.ones(uv.shape[:2], bool), K, X_CW[:3, 2], MonocularConfig(),
                            base=base)
    end_W = X_WC @ motion_C[-1] @ X_CW
    R_err = end_W[:3, :3] @ poses[-1][:3, :3].T
    angle = np.degrees(np.arccos(np.clip((np.trace(R_err) - 1) / 2, -1, 1)))
    c_est = end_W[:3, :3] @ centre + end_W[:3, 3]
    c_true = poses[-1][:3, :3] @ centre + poses[-1][:3, 3]
    assert np.linalg.norm(c_est - c_true) < 0.015 and angle < 6.0, (c_est, c_true, angle)
    if tilt_deg == 0:
        mid = X_WC @ motion_C[T // 2] @ X_CW
        assert np.degrees(np.arccos(np.clip(mid[2, 2], -1, 1))) < 1.0


@pytest.mark.parametrize("drag", ["shrink", "tip"])
def test_a_standing_object_dragged_keypoints_do_not_sink_it_into_the_table(drag):
    """A box standing on the table whose tracked keypoints a hand drags
    while it stays (they close in on one upper corner, as under closing
    fingers): given its base, the pose solve keeps the base out of the table
    (within 5 mm) and the box untilted; without it the solve sinks the box
    along the camera's ray or tips it into the table by more than 1 cm."""
    X_WC = camera_looking_down()
    X_CW = np.linalg.inv(X_WC)
    proxy = CylinderProxy(np.array([0.0, 0.05, 0.0]), 0.035, 0.12)
    model_W = cylinder_surface(proxy, X_WC[:3, 3], 300)[::6]
    model_C = model_W @ X_CW[:3, :3].T + X_CW[:3, 3]
    T = 30
    uv0 = _tracked(model_W, [np.eye(4)], X_WC)[0]
    corner = uv0[np.argmin(uv0[:, 1] + (uv0[:, 0] if drag == "tip" else 0.0))]
    uv = np.array([uv0 + 0.3 * a * (corner - uv0) for a in np.linspace(0, 1, T)])
    base_C = base_ring(proxy) @ X_CW[:3, :3].T + X_CW[:3, 3]

    def lowest(motion_C):
        X_W = X_WC @ motion_C[-1] @ X_CW
        return float((base_ring(proxy) @ X_W[:3, :3].T + X_W[:3, 3])[:, 2].min())

    seen = np.ones(uv.shape[:2], bool)
    free = solve_motion(model_C, uv, seen, K, X_CW[:3, 2], MonocularConfig())
    kept = solve_motion(model_C, uv, seen, K, X_CW[:3, 2], MonocularConfig(),
                        base=(base_C, X_CW[:3, 3]))
    assert lowest(free) < -0.01
    assert lowest(kept) > -0.005
    end_W = X_WC @ kept[-1] @ X_CW
    assert np.degrees(np.arccos(np.clip(end_W[2, 2], -1, 1))) < 1.0  # Standing: not tipped.


def test_an_object_left_floating_is_set_down_on_its_support():
    """The end pose of a mug 4 cm too high over a coaster slides along the
    camera ray until its bottom is on the coaster's top, ramped in over the
    motion; the refit footprint, where given, wins."""
    X_WC = camera_looking_down()
    X_CW = np.linalg.inv(X_WC)
    mug = cylinder_surface(CylinderProxy(np.array([0.0, 0.0, 0.0]), 0.04, 0.1), X_WC[:3, 3], 500)
    coaster = cylinder_surface(CylinderProxy(np.array([0.2, 0.0, 0.0]), 0.05, 0.008), X_WC[:3, 3], 500)
    to_C = lambda P: P @ X_CW[:3, :3].T + X_CW[:3, 3]  # noqa: E731
    floating = _pose(t=(0.2, 0.0, 0.048))
    T = 20
    motion_W = [_pose(t=(0.2 * a, 0.0, 0.048 * a)) for a in np.linspace(0, 1, T)]
    motion_C = np.array([X_CW @ X @ X_WC for X in motion_W])
    weight = np.linspace(0, 1, T)
    out = settle_on_support(motion_C, to_C(mug), [to_C(coaster)], X_WC, weight)
    end_W = X_WC @ out[-1] @ X_CW
    bottom = (mug @ end_W[:3, :3].T + end_W[:3, 3])[:, 2].min()
    assert bottom == pytest.approx(0.008, abs=0.002)
    assert np.allclose(out[0], np.eye(4))
    assert not np.allclose(floating, end_W)
    seen = np.array([0.21, 0.01, 0.008])
    out = settle_on_support(motion_C, to_C(mug), [to_C(coaster)], X_WC, weight,
                            refit=lambda support: seen, centre0_C=to_C(np.zeros((1, 3)))[0])
    end_W = X_WC @ out[-1] @ X_CW
    assert np.allclose(end_W[:2, 3], seen[:2], atol=1e-6)


def test_plane_frame_puts_the_camera_at_the_height_asked():
    n = assumed_normal(30.0)
    X_CW = plane_frame(n, K, 0.7)
    X_WC = np.linalg.inv(X_CW)
    assert X_WC[2, 3] == pytest.approx(0.7)
    assert np.allclose(X_CW[:3, 2], n)


def test_flat_objects_are_their_mask_on_the_plane_of_their_top():
    from orion_drake.planning.monocular import flat_surface

    X_WC = camera_looking_down()
    board = np.zeros((480, 640), bool)
    board[300:360, 200:420] = True  # A long board seen from the front.
    P = flat_surface(board, 0.01, K, X_WC, 500)
    assert np.allclose(P[:, 2], 0.01)
    X_CW = np.linalg.inv(X_WC)
    uv = project(P @ X_CW[:3, :3].T + X_CW[:3, 3], K)
    assert uv[:, 0].min() >= 199 and uv[:, 0].max() <= 420 and uv[:, 1].min() >= 299
    extent = np.ptp(P[:, :2], axis=0)
    assert extent[0] > 1.5 * extent[1]  # Not a round cylinder.


def _scene_with_moved_patch(rng):
    """(first frame, last frame, the moved object's first-frame mask, a
    still object of the same colour's mask): a red block moved right on a
    grey table, another red block that stays."""
    table = np.full((240, 320, 3), 120, np.uint8) + rng.integers(0, 6, (240, 320, 3)).astype(np.uint8)
    first, last = table.copy(), table.copy()
    red = np.array([200, 40, 40], np.uint8)
    first[100:130, 40:80] = red
    last[110:140, 200:240] = red
    for img in (first, last):
        img[30:60, 150:190] = red
    moved = np.zeros((240, 320), bool)
    moved[100:130, 40:80] = True
    still = np.zeros((240, 320), bool)
    still[30:60, 150:190] = True
    return first, last, moved, still


def test_a_moved_object_is_found_where_the_image_changed_in_its_colour():
    from orion_drake.planning.monocular import relocate_by_change

    first, last, moved, still = _scene_with_moved_patch(np.random.default_rng(0))
    # The tracked keypoints put it far off (they drifted): the change wins.
    (found,) = relocate_by_change(first, last, [moved], [np.array([60.0, 200.0])])
    vv, uu = np.nonzero(found)
    assert 195 <= uu.min() and uu.max() <= 245 and 105 <= vv.min() and vv.max() <= 145
    # Nothing changed: nothing is found.
    (none,) = relocate_by_change(first, first, [moved], [np.array([60.0, 115.0])])
    assert none is None


def test_the_settling_onto_the_support_starts_where_the_object_leaves_its_place():
    """The settling of an RGB-only object onto its support is spread from
    the first frame its median keypoint has gone the moving threshold (spread
    from the video's start, it sank a still carton under the table)."""
    from orion_drake.planning.build_plan import _left_its_place

    displacement = np.r_[np.zeros(10), np.full(10, 12.0), 16.0 + np.arange(20)]
    assert _left_its_place(0, displacement, 15.0) == 20
    assert _left_its_place(25, displacement, 15.0) == 25
    assert _left_its_place(3, np.zeros(40), 15.0) == 3


def test_rest_schedule_and_repeated_targets():
    from orion_drake.planning.build_plan import (Keyframes, StepObjects, _less, _repeated_target_cuts,
                                                 _rest_schedule)

    def _without_repeated_targets(k, step_objects):
        return _less(k, _repeated_target_cuts(k, step_objects))

    d = np.r_[np.zeros(30), np.linspace(0, 100, 30), np.full(40, 100.0)]  # Moves from 30 to 60.
    start, rest = _rest_schedule(d, [20, 45, 70, 90], 15.0)
    assert (start, rest) == (20, 70)
    k = Keyframes([10, 20, 30, 40], np.zeros((50, 2)), [0, 1], 15.0)
    merged = _without_repeated_targets(k, [StepObjects(0, 0, None), StepObjects(1, 0, 1),
                                           StepObjects(2, 1, 0)])
    assert merged.frames == [10, 30, 40]
    assert _without_repeated_targets(k, [StepObjects(0, 0, 1), StepObjects(2, 1, 0)]) is k


def test_the_last_keyframe_ends_a_motion_the_hand_leaving_drags_on_a_little():
    """An object carried 150 px between keyframes 70 and 110, whose keypoints
    the leaving hand drags 18 px back afterwards (more than the 15 px
    threshold), rests from keyframe 110; one still travelling 60 px after
    its last keyframe rests only from the video's last frame."""
    from orion_drake.planning.build_plan import _rest_schedule

    carry = np.r_[np.zeros(70), np.linspace(0, 150, 41), np.linspace(150, 132, 20), np.full(35, 132.0)]
    assert _rest_schedule(carry, [70, 110], 15.0) == (70, 110)
    going_on = np.r_[np.zeros(70), np.linspace(0, 150, 41), np.linspace(150, 210, 55)]
    assert _rest_schedule(going_on, [70, 110], 15.0) == (70, len(going_on) - 1)


def test_a_skin_coloured_object_still_held_at_the_end_is_seen_held():
    """Without hand landmarks: an orange carton (it passes the skin test)
    held in a skin-coloured hand in the video's last frame is held; moved
    there alone (its own colours new in the box, no hand) it is not."""
    from orion_drake.perception.hands import skin_mask
    from orion_drake.planning.build_plan import _held_at_end

    table, orange, hand = (120, 125, 135), (200, 130, 60), (225, 170, 135)
    rgb0 = np.full((120, 160, 3), table, np.uint8)
    rgb0[40:80, 20:45] = orange
    mask0 = np.all(rgb0 == orange, axis=2)
    assert skin_mask(rgb0)[mask0].mean() > 0.3 and skin_mask(np.array([[hand]], np.uint8))[0, 0]
    box = (85, 30, 140, 95)  # Where the carton is at the end (padded).
    alone = np.full_like(rgb0, table)
    alone[45:80, 100:125] = orange
    held = alone.copy()
    held[40:70, 92:132] = hand
    held[70:80, 100:125] = orange
    assert _held_at_end(None, held, box, mask0, rgb0)
    assert not _held_at_end(None, alone, box, mask0, rgb0)


def test_a_pour_takes_the_object_beside_it_and_a_support_does_not_move_after_a_placing():
    """RGB-only step objects: a carton tilted at a bowl's rim makes no
    contact and its lifted pose is not over the bowl: the bowl beside it in
    the image is its reference, not a box far off. And a step that moves the
    coaster right after the mug was put on it is dropped (what moved was the
    mug's keypoints dragging the coaster's)."""
    from orion_drake.perception.tracking import KeypointTracks
    from orion_drake.planning.build_plan import (Keyframes, StepObjects, _beside_in_image,
                                                 _rgb_only_keyframes, _support_move_ends)

    def square(u, v, half=20.0):
        return np.array([[u - half, v - half], [u + half, v - half], [u - half, v + half], [u + half, v + half]])

    # Frame 1: the carton (0) at (300, 200), the bowl (1) 50 px right of it
    # (a gap of 10 px), a box (2) far off at (100, 400).
    uv = np.stack([np.concatenate([square(300, 100), square(350, 200), square(100, 400)]),
                   np.concatenate([square(300, 200), square(350, 200), square(100, 400)])])
    kp = KeypointTracks(uv, np.ones(uv.shape[:2], bool), np.repeat([0, 1, 2], 4), None, None)
    assert _beside_in_image(kp, 0, 1, reach=0.5) == 1
    assert _beside_in_image(kp, 0, 0, reach=0.5) is None  # Frame 0: 60 px above the bowl's box.
    assert _beside_in_image(kp, 2, 1, reach=0.5) is None

    k = Keyframes([65, 109, 144], np.zeros((150, 2)), [0, 1], 15.0)
    assert _support_move_ends(k, [StepObjects(0, 0, 1), StepObjects(1, 1, 0)]) == {144}
    other = [StepObjects(0, 0, 1), StepObjects(1, 2, 1)]  # Another object onto it: kept.
    assert _support_move_ends(k, other) == set()
    # The drag cut in two: both its ends go, with the carry's end kept.
    k4 = Keyframes([54, 109, 122, 137], np.zeros((150, 2)), [0, 1], 15.0)
    dragged = [StepObjects(0, 0, 1), StepObjects(1, 1, 0), StepObjects(2, 1, 0)]
    assert _support_move_ends(k4, dragged) == {122, 137}
    assert _rgb_only_keyframes(k4, dragged)[0].frames == [54, 109]

    # A carry cut in two (steps 0 and 1 move the mug), then the coaster
    # dragged: both drops read the keyframes the segments index.
    k = Keyframes([60, 80, 109, 144], np.zeros((150, 2)), [0, 1], 15.0)
    kept, notes = _rgb_only_keyframes(k, [StepObjects(0, 0, None), StepObjects(1, 0, 1),
                                          StepObjects(2, 1, 0)])
    assert kept.frames == [60, 109] and len(notes) == 2
    assert _rgb_only_keyframes(k, [StepObjects(0, 0, 1)]) == (k, [])


def test_a_whole_cylinder_proxy_has_its_footprint_middle_on_its_axis():
    from orion_drake.policy.pose_warping import footprint_centre

    X_WC = camera_looking_down()
    proxy = CylinderProxy(np.array([0.05, 0.1, 0.0]), 0.04, 0.09)
    seen = cylinder_surface(proxy, X_WC[:3, 3], 600)
    whole = cylinder_surface(proxy, X_WC[:3, 3], 600, whole=True)
    assert np.linalg.norm(footprint_centre(whole)[:2] - proxy.centre_W[:2]) < 0.002
    assert np.linalg.norm(footprint_centre(seen)[:2] - proxy.centre_W[:2]) > 0.003


def test_a_depth_estimator_turns_an_rgb_video_into_an_rgbd_plan(tmp_path):
    """The plug-in interface, with an 'estimator' that reads the synthetic
    demo's own depth: the RGB-only copy of the demo planned with it gives
    the RGB-D plan's keyframes and steps; an unknown name is one error."""
    from orion_drake.errors import OrionError
    from orion_drake.perception.depth_estimation import register_depth_estimator
    from orion_drake.planning.build_plan import PlanConfig, build_plan
    from orion_drake.plan_cache import cached_demo, plan_for_demo
    from orion_drake.video import DemoWriter, open_demo

    demo_dir = cached_demo("mug_on_coaster", "office", 0, progress=False)
    source = open_demo(demo_dir)
    with DemoWriter(tmp_path / "rgb", source.camera, with_depth=False) as w:
        for _, rgb, _ in source.frames():
            w.add_frame(rgb)

    import hashlib

    index = {hashlib.md5(rgb.tobytes()).hexdigest(): i for i, rgb, _ in source.frames()}

    class FromTheRecording:
        def estimate(self, rgb, K):
            return source.depth(index[hashlib.md5(np.ascontiguousarray(rgb).tobytes()).hexdigest()])

    register_depth_estimator("recorded", FromTheRecording)
    rgbd, _ = plan_for_demo(demo_dir, progress=False)
    estimated, _ = build_plan(tmp_path / "rgb", PlanConfig(depth_estimator="recorded"))
    assert estimated.has_depth and estimated.lift is None
    assert estimated.keyframes == rgbd.keyframes
    assert [(s.target, s.reference) for s in estimated.steps] == [(s.target, s.reference) for s in rgbd.steps]
    assert any("estimator 'recorded'" in n for n in estimated.notes)
    with pytest.raises(OrionError, match="unknown depth estimator 'nope'"):
        build_plan(tmp_path / "rgb", PlanConfig(depth_estimator="nope"))
