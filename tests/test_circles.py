"""The plane of a circle from its image (``perception.circles``): a round
object's outline gives the table's normal from the intrinsics alone."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from orion_drake.geometry import look_at
from orion_drake.perception.circles import circle_plane_normals, ellipse_conic, ellipse_of_mask

K = np.array([[615.0, 0.0, 319.5], [0.0, 615.0, 239.5], [0.0, 0.0, 1.0]])


def _camera(eye, target) -> np.ndarray:
    """X_CW (4x4) of a camera at ``eye`` looking at ``target``, world z up."""
    return look_at(np.asarray(eye, float), np.asarray(target, float)).inverse().GetAsMatrix4()


def _circle_pixels(X_CW, centre_W, radius, n=400) -> np.ndarray:
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    p_W = np.stack([centre_W[0] + radius * np.cos(t), centre_W[1] + radius * np.sin(t),
                    np.full(n, centre_W[2])], axis=1)
    p_C = p_W @ X_CW[:3, :3].T + X_CW[:3, 3]
    return (p_C[:, :2] / p_C[:, 2:]) * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]


def _angle_deg(a, b) -> float:
    return float(np.degrees(np.arccos(np.clip(np.dot(a, b), -1.0, 1.0))))


@pytest.mark.parametrize("eye, centre", [
    ((0.9, 0.3, 0.6), (0.45, 0.0, 0.0)),
    ((0.2, -0.7, 0.45), (0.5, 0.1, 0.005)),
    ((1.2, 0.6, 1.1), (0.3, -0.2, 0.0)),
])
def test_one_of_the_two_normals_is_the_tables(eye, centre):
    """A coaster (5.5 cm radius) on the table, seen from three viewpoints:
    the ellipse fitted to its projected outline gives two candidate normals,
    one of them the table's normal (world z in the camera frame) to within
    a tenth of a degree; from its filled mask (pixel outline), within 2 deg."""
    X_CW = _camera(eye, (0.45, 0.0, 0.0))
    up_C = X_CW[:3, :3] @ np.array([0.0, 0.0, 1.0])
    uv = _circle_pixels(X_CW, centre, 0.055)
    (cu, cv), (a, b), angle = cv2.fitEllipse(uv.astype(np.float32))
    n1, n2 = circle_plane_normals(ellipse_conic((cu, cv), (a, b), angle), K)
    assert min(_angle_deg(n1, up_C), _angle_deg(n2, up_C)) < 0.1
    assert n1[2] < 0 and n2[2] < 0  # Both face the camera.
    mask = np.zeros((480, 640), np.uint8)
    cv2.fillPoly(mask, [np.round(uv).astype(np.int32)], 1)
    fitted = ellipse_of_mask(mask.astype(bool))
    n1, n2 = circle_plane_normals(ellipse_conic(*fitted), K)
    assert min(_angle_deg(n1, up_C), _angle_deg(n2, up_C)) < 2.0


def test_a_circle_seen_head_on_has_one_normal():
    """Seen straight down its axis the image is a circle: both candidates
    are the viewing direction."""
    C = ellipse_conic((319.5, 239.5), (100.0, 100.0), 0.0)
    n1, n2 = circle_plane_normals(C, K)
    np.testing.assert_allclose(n1, [0.0, 0.0, -1.0], atol=1e-6)
    np.testing.assert_allclose(n2, [0.0, 0.0, -1.0], atol=1e-6)


def test_bad_input():
    with pytest.raises(ValueError, match="positive axes"):
        ellipse_conic((0, 0), (0.0, 3.0), 0.0)
    assert ellipse_of_mask(np.zeros((10, 10), bool)) is None


def test_table_normal_from_the_discs_on_it():
    """A coaster and a plate on the table and a box beside them: the two
    discs are found (the box's outline is no ellipse), the right one of each
    disc's two candidates is taken, and the table's normal comes out within
    2 deg of the truth (from pixel masks)."""
    from orion_drake.perception.circles import table_normal_from_discs

    X_CW = _camera((0.95, 0.35, 0.62), (0.45, 0.0, 0.0))
    up_C = X_CW[:3, :3] @ np.array([0.0, 0.0, 1.0])
    masks = []
    for centre, radius in (((0.45, -0.1, 0.0), 0.055), ((0.4, 0.15, 0.0), 0.11)):
        m = np.zeros((480, 640), np.uint8)
        cv2.fillPoly(m, [np.round(_circle_pixels(X_CW, centre, radius)).astype(np.int32)], 1)
        masks.append(m.astype(bool))
    box = np.zeros((480, 640), bool)
    box[100:160, 400:470] = True
    result = table_normal_from_discs([masks[0], box, masks[1]], K)
    assert result.discs == [0, 2]
    assert _angle_deg(result.normal_C, up_C) < 2.0
    assert result.spread_deg < 3.0  # Half outlines of pixel masks: a little noisier.
    assert table_normal_from_discs([box], K) is None
