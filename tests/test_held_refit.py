"""Plan generation: the pose of an object still held at a keyframe (a pour)
corrected against the depth image, where the hand's motion and keypoints
sliding over a turning face leave the tracked turn short of the real one.
Rendered here by a z-buffer (no simulator)."""

import dataclasses as dc

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from orion_drake.perception.objects import TablePlane
from orion_drake.planning.build_plan import HeldRefitConfig, _refit_held

K = np.array([[600.0, 0.0, 320.0], [0.0, 600.0, 240.0], [0.0, 0.0, 1.0]])
H, W = 480, 640
BOX, HAND = (240, 150, 30), (200, 160, 140)
X_WC = RigidTransform(RotationMatrix.MakeXRotation(-2.2), [0.5, -0.55, 0.45])
"""The camera, 0.75 m from the box, looking down at it."""


def _box_surface(step=0.002):
    """Points on a 6.5 x 4.5 x 11 cm box in its frame (bottom centre)."""
    lx, ly, lz = 0.065, 0.045, 0.11
    xs, ys, zs = (np.arange(-a / 2, a / 2 + 1e-9, step) for a in (lx, ly, lz))
    zs = zs + lz / 2
    pts = [(x, y, z) for x in xs for y in ys for z in (0.0, lz)]
    pts += [(x, s * ly / 2, z) for x in xs for z in zs for s in (-1, 1)]
    pts += [(s * lx / 2, y, z) for y in ys for z in zs for s in (-1, 1)]
    return np.array(pts)


def _render(clouds_W):
    """Depth (m) and colour images of the clouds [(points_W, rgb)], nearest
    wins, the table (grey) behind them; and each cloud's seen points (camera frame)."""
    depth = np.full((H, W), np.inf)
    label = np.full((H, W), -1)
    projected = []
    for k, (pts, _) in enumerate(clouds_W):
        p_C = X_WC.inverse().multiply(pts.T).T
        u = np.round(K[0, 0] * p_C[:, 0] / p_C[:, 2] + K[0, 2]).astype(int)
        v = np.round(K[1, 1] * p_C[:, 1] / p_C[:, 2] + K[1, 2]).astype(int)
        projected.append((p_C, u, v))
        for du in (-1, 0, 1):
            for dv in (-1, 0, 1):
                uu, vv = u + du, v + dv
                ok = (uu >= 0) & (uu < W) & (vv >= 0) & (vv < H)
                closer = p_C[ok, 2] < depth[vv[ok], uu[ok]]
                np.minimum.at(depth, (vv[ok], uu[ok]), p_C[ok, 2])
                label[vv[ok][closer], uu[ok][closer]] = k
    rgb = np.full((H, W, 3), 120, np.uint8)
    for k, (_, colour) in enumerate(clouds_W):
        rgb[label == k] = colour
    seen = [p_C[p_C[:, 2] <= depth[np.clip(v, 0, H - 1), np.clip(u, 0, W - 1)] + 0.003]
            for p_C, u, v in projected]
    return np.where(np.isfinite(depth), depth, 0.0).astype(np.float32), rgb, seen


class _Video:
    def __init__(self, frames):
        self._frames = frames

    def rgb(self, f):
        return self._frames[f][1]

    def depth(self, f):
        return self._frames[f][0]


def _pour(tracked_tilt_deg, true_tilt_deg=60.0, hand_gap=0.0):
    """(video, the box's first-frame surface and colours, tracks, hand points
    function) of a box lifted 15 cm and tilted ``true_tilt_deg`` about its y
    axis at frame 1, tracked as tilted by ``tracked_tilt_deg``; a hand
    (a 4 cm ball) holds it at its side, ``hand_gap`` m from it."""
    box = _box_surface()
    X_WB0 = RigidTransform(RotationMatrix.MakeZRotation(0.4), [0.5, 0.0, 0.0])

    def lifted(tilt_deg):
        turn = RotationMatrix.MakeYRotation(np.radians(tilt_deg))
        return RigidTransform(X_WB0.rotation() @ turn, [0.5, 0.0, 0.15])

    X_WB1 = lifted(true_tilt_deg)
    ball = np.random.default_rng(0).normal(size=(3000, 3))
    ball = 0.04 * ball / np.linalg.norm(ball, axis=1, keepdims=True)
    hand_W = X_WB1.multiply(np.array([0.0, 0.0225 + 0.04 + hand_gap, 0.06])) + ball
    d0, rgb0, (seen0,) = _render([(X_WB0.multiply(box.T).T, BOX)])
    d1, rgb1, (_, hand_C) = _render([(X_WB1.multiply(box.T).T, BOX), (hand_W, HAND)])
    X_CW = X_WC.inverse().GetAsMatrix4()

    def motion(X_WB):
        return X_CW @ (X_WB @ X_WB0.inverse()).GetAsMatrix4() @ X_WC.GetAsMatrix4()

    tracks = type("Tracks", (), {})()
    tracks.X_C0C = np.stack([[np.eye(4), motion(lifted(tracked_tilt_deg))]])
    cloud0 = (seen0, np.tile(np.array(BOX) / 255.0, (len(seen0), 1)))
    return _Video([(d0, rgb0), (d1, rgb1)]), cloud0, tracks, (lambda rgb, depth: hand_C)


def _tilt_deg(X_C0C):
    R = X_WC.rotation().matrix() @ X_C0C[:3, :3] @ X_WC.rotation().matrix().T
    return float(np.degrees(np.arccos(np.clip(R[2, 2], -1.0, 1.0))))


def test_a_held_box_turned_further_than_tracked_is_refitted_to_its_view():
    plane = TablePlane(X_WC.inverse(), 1.0)
    video, cloud0, tracks, hand = _pour(tracked_tilt_deg=35.0)
    C = _refit_held(video, 0, 1, cloud0, tracks, K, hand, plane, HeldRefitConfig())
    assert C is not None
    assert abs(_tilt_deg(C @ tracks.X_C0C[0, 1]) - 60.0) < 5.0
    # Disabled, or the hand not at the object: no correction.
    off = dc.replace(HeldRefitConfig(), enabled=False)
    assert _refit_held(video, 0, 1, cloud0, tracks, K, hand, plane, off) is None
    video, cloud0, tracks, hand = _pour(tracked_tilt_deg=35.0, hand_gap=0.06)
    assert _refit_held(video, 0, 1, cloud0, tracks, K, hand, plane, HeldRefitConfig()) is None


def test_a_held_box_tracked_right_is_left_alone():
    plane = TablePlane(X_WC.inverse(), 1.0)
    video, cloud0, tracks, hand = _pour(tracked_tilt_deg=60.0)
    C = _refit_held(video, 0, 1, cloud0, tracks, K, hand, plane, HeldRefitConfig())
    assert C is None or np.degrees(np.arccos(np.clip((np.trace(C[:3, :3]) - 1) / 2, -1, 1))) < 2.0
