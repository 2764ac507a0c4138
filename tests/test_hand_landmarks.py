"""The learned hand detector: its geometry (PnP, contact point, aperture),
its registry and fallback, its install (one OpenCV), and MediaPipe on a real
video."""

from __future__ import annotations

import importlib.metadata
import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from orion_drake.errors import OrionError
from orion_drake.perception import hand_landmarks as hl
from orion_drake.perception.hand_landmarks import (
    INDEX_TIP,
    MIDDLE_MCP,
    THUMB_TIP,
    WRIST,
    HandLandmarks,
    make_hand_detector,
    register_hand_detector,
)

REAL = Path(__file__).resolve().parents[2] / "shared" / "real_videos"
K = np.array([[600.0, 0.0, 319.5], [0.0, 600.0, 239.5], [0.0, 0.0, 1.0]])


def _hand_frame_points(rng) -> np.ndarray:
    """(21, 3) a hand-sized, non-planar landmark set (m) about its centre."""
    p = rng.uniform(-0.05, 0.05, size=(21, 3))
    p[:, 2] *= 0.4
    return p - p.mean(axis=0)


def _seen(p_H, R, p) -> HandLandmarks:
    p_C = p_H @ R.T + p
    uv = p_C[:, :2] / p_C[:, 2:] * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
    return HandLandmarks(uv, p_H, 0.9, "Right")


def test_pnp_recovers_the_hands_metric_pose_in_the_camera():
    rng = np.random.default_rng(0)
    p_H = _hand_frame_points(rng)
    R = cv2.Rodrigues(np.array([0.3, -0.5, 0.2]))[0]
    p = np.array([0.05, -0.08, 0.55])
    hand = _seen(p_H, R, p)
    R_est, p_est = hand.pose_in_camera(K)
    np.testing.assert_allclose(p_est, p, atol=1e-6)
    np.testing.assert_allclose(R_est, R, atol=1e-6)
    np.testing.assert_allclose(hand.landmarks_in_camera(K), p_H @ R.T + p, atol=1e-6)
    # The scale is metric: the same pixels from a hand twice as large are twice as far.
    far = HandLandmarks(hand.uv, 2 * p_H, 0.9)
    assert far.pose_in_camera(K)[1][2] == pytest.approx(2 * p[2], rel=1e-6)


def test_contact_point_aperture_and_palm():
    p_H = np.zeros((21, 3))
    p_H[THUMB_TIP], p_H[INDEX_TIP] = [0.0, 0.0, 0.0], [0.03, 0.04, 0.0]
    p_H[WRIST], p_H[MIDDLE_MCP] = [0.0, 0.0, 0.0], [0.0, 0.09, 0.0]
    uv = np.zeros((21, 2))
    uv[THUMB_TIP], uv[INDEX_TIP] = [100.0, 200.0], [120.0, 240.0]
    hand = HandLandmarks(uv, p_H, 1.0)
    np.testing.assert_allclose(hand.contact_uv(), [110.0, 220.0])
    assert hand.aperture() == pytest.approx(0.05)
    assert hand.palm_length() == pytest.approx(0.09)


def test_detector_registry_and_skin_fallback(monkeypatch):
    assert make_hand_detector("skin") is None
    with pytest.raises(OrionError, match="unknown hand detector 'nope'"):
        make_hand_detector("nope")
    with pytest.raises(OrionError, match="reserved"):
        register_hand_detector("auto", lambda: None)

    class Fixed:
        def detect(self, rgb):
            return [HandLandmarks(np.zeros((21, 2)), np.zeros((21, 3)), 1.0)]

        def close(self):
            pass

    monkeypatch.setitem(hl.HAND_DETECTORS, "fixed", Fixed)
    assert len(make_hand_detector("fixed").detect(np.zeros((4, 4, 3), np.uint8))) == 1
    # Without mediapipe, "auto" falls back to the skin-colour hand (None).
    monkeypatch.setattr(hl, "mediapipe_available", lambda: False)
    assert make_hand_detector("auto") is None


def test_exactly_one_opencv_provides_cv2():
    opencv = sorted({d.metadata["Name"].lower() for d in importlib.metadata.distributions()
                     if (d.metadata["Name"] or "").lower().startswith("opencv")})
    assert opencv == ["opencv-python-headless"], opencv


needs_mediapipe = pytest.mark.skipif(
    not hl.mediapipe_available() and not os.environ.get("CI"),
    reason="mediapipe not installed (the README's setup command installs it)")


@needs_mediapipe
@pytest.mark.skipif(not (REAL / "place_mug.mp4").is_file(), reason="../shared/real_videos not present")
def test_mediapipe_finds_the_real_hand_at_metric_scale():
    """On the ORION authors' place_mug video (every 10th frame): a hand in
    (nearly) every frame, an adult palm from the metric landmarks, and a PnP
    range of an arm's length at a 60 degree field of view."""
    capture = cv2.VideoCapture(str(REAL / "place_mug.mp4"))
    frames = []
    i = 0
    while True:
        ok, bgr = capture.read()
        if not ok:
            break
        if i % 10 == 0:
            frames.append(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
        i += 1
    detector = make_hand_detector("mediapipe")
    hands = [detector.detect(rgb) for rgb in frames]
    detector.close()
    found = [h[0] for h in hands if h]
    assert len(found) >= 0.9 * len(frames), (len(found), len(frames))
    assert 0.06 < np.median([h.palm_length() for h in found]) < 0.11
    W = frames[0].shape[1]
    f = 0.5 * W / np.tan(np.radians(30.0))
    K_video = np.array([[f, 0, (W - 1) / 2], [0, f, (frames[0].shape[0] - 1) / 2], [0, 0, 1]])
    ranges = [np.linalg.norm(h.pose_in_camera(K_video)[1]) for h in found]
    assert 0.25 < np.median(ranges) < 1.2
    for h in found:
        assert h.uv.shape == (21, 2) and h.p_H.shape == (21, 3) and 0 < h.score <= 1


def test_rgb_only_grasp_node_from_landmarks():
    """The contact point between thumb and index tips closes the grip on the
    object whose mask it touches, if that object moves with the hand."""
    from orion_drake.planning.build_plan import _landmark_grasp_node

    masks = {0: np.zeros((100, 100), bool), 1: np.zeros((100, 100), bool)}
    masks[0][40:60, 40:60] = True
    masks[1][40:60, 80:95] = True
    uv = np.zeros((21, 2))
    uv[THUMB_TIP], uv[INDEX_TIP] = [60.0, 45.0], [66.0, 55.0]  # Contact (63, 50): 3 px off mask 0.
    hand = HandLandmarks(uv, np.zeros((21, 3)), 1.0)
    ids = {0: "o0", 1: "o1"}
    node = _landmark_grasp_node(hand, masks, [0, 1], ids, moving_near={0}, contact_pixels=12.0)
    assert node.closed and node.object_id == "o0"
    np.testing.assert_allclose(node.contact_uv, [63.0, 50.0])
    # The object it touches does not move with it: the grip is open.
    assert not _landmark_grasp_node(hand, masks, [0, 1], ids, set(), 12.0).closed
    # Too far from any object.
    assert not _landmark_grasp_node(hand, masks, [0, 1], ids, {0, 1}, 2.0).closed


def test_plan_refuses_an_unknown_hand_detector(tmp_path):
    from orion_drake.planning.build_plan import PlanConfig, build_plan

    with pytest.raises(OrionError, match="unknown hand detector 'nope'"):
        build_plan(tmp_path / "missing-demo-is-not-reached", PlanConfig(hand_detector="nope"))


def test_rgbd_grasp_node_lifts_the_landmark_contact_by_depth():
    """With depth, the contact pixel between thumb and index tips becomes a
    3D point (table frame) on the surface it touches; no depth there: None
    (the skin-colour hand takes over)."""
    from orion_drake.planning.build_plan import _landmark_grasp_node_3d

    depth = np.zeros((480, 640), np.float32)
    depth[200:280, 280:360] = 0.5  # A patch of surface half a metre away.
    vv, uu = np.mgrid[200:280:4, 280:360:4]
    z = np.full(uu.size, 0.5)
    cloud = np.stack([(uu.ravel() - K[0, 2]) * z / K[0, 0],
                      (vv.ravel() - K[1, 2]) * z / K[1, 1], z], axis=1)
    uv = np.zeros((21, 2))
    uv[THUMB_TIP], uv[INDEX_TIP] = [310.0, 230.0], [330.0, 250.0]
    hand = HandLandmarks(uv, np.zeros((21, 3)), 1.0)
    X_WC = np.eye(4)
    X_WC[:3, 3] = [0.1, 0.0, 0.0]
    clouds = {0: cloud, 1: cloud + [0.3, 0.0, 0.0]}
    node = _landmark_grasp_node_3d(hand, depth, K, X_WC, [0, 1], {0: "o0", 1: "o1"},
                                   clouds.__getitem__, {0}, 0.02)
    assert node.closed and node.object_id == "o0"
    expected_C = np.array([(320 - K[0, 2]) * 0.5 / K[0, 0], (240 - K[1, 2]) * 0.5 / K[1, 1], 0.5])
    np.testing.assert_allclose(node.contact_W, expected_C + [0.1, 0.0, 0.0], atol=1e-9)
    assert not _landmark_grasp_node_3d(hand, depth, K, X_WC, [0, 1], {0: "o0", 1: "o1"},
                                       clouds.__getitem__, set(), 0.02).closed
    depth[:] = 0.0
    assert _landmark_grasp_node_3d(hand, depth, K, X_WC, [0, 1], {0: "o0", 1: "o1"},
                                   clouds.__getitem__, {0}, 0.02) is None
