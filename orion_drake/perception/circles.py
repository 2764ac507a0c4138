"""The plane of a circle from its image: a round object's rim, a plate or a
coaster seen as an ellipse gives the orientation of the plane it lies in,
from the intrinsics alone (no depth). A building block of RGB-only table
plane estimation.

Pixel (u, v): u right, v down; camera frame C: +z forward, +x right, +y down.
An ellipse is a conic: points x = (u, v, 1) with x^T C x = 0. The rays
through it form the cone Q = K^T C K in C. A circle in a plane with unit
normal n (in C) projects to that cone exactly when, in Q's eigenbasis
(eigenvalues l1 >= l2 > 0 > l3, signs fixed so that two are positive), n is
one of the two directions

    n = V [ +-sqrt((l1 - l2) / (l1 - l3)), 0, sqrt((l2 - l3) / (l1 - l3)) ]

(turned to face the camera); which of the two is the plane's the image of one
circle cannot tell.
"""

from __future__ import annotations

import cv2
import numpy as np


def ellipse_conic(centre, axes, angle_deg: float) -> np.ndarray:
    """(3, 3) the symmetric conic matrix (scaled to unit norm) of the ellipse
    with ``centre`` (u, v) px, full ``axes`` lengths (a, b) px along its own
    x and y, turned by ``angle_deg`` from the image's u axis towards v (the
    convention of ``cv2.fitEllipse``)."""
    a, b = 0.5 * float(axes[0]), 0.5 * float(axes[1])
    if a <= 0 or b <= 0:
        raise ValueError(f"an ellipse needs positive axes, got {axes}")
    t = np.radians(angle_deg)
    R = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
    A = R @ np.diag([1.0 / a**2, 1.0 / b**2]) @ R.T
    c = np.asarray(centre, float)
    C = np.zeros((3, 3))
    C[:2, :2] = A
    C[:2, 2] = C[2, :2] = -A @ c
    C[2, 2] = c @ A @ c - 1.0
    return C / np.linalg.norm(C)


def ellipse_of_mask(mask: np.ndarray) -> tuple[tuple[float, float], tuple[float, float], float] | None:
    """(centre, axes, angle) of the ellipse fitted (``cv2.fitEllipse``) to
    the outer contour of a (H, W) bool mask's largest region; None when it
    has fewer than 5 contour points."""
    m = np.ascontiguousarray(mask, dtype=np.uint8)
    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return None
    contour = max(contours, key=cv2.contourArea)
    if len(contour) < 5:
        return None
    (u, v), (a, b), angle = cv2.fitEllipse(contour)
    return (u, v), (a, b), angle


def circle_plane_normals(C: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The two unit normals (in the camera frame, each pointing towards the
    camera: n . z < 0) of the planes in which a circle could lie whose image
    is the ellipse ``C`` (3x3 conic) seen with intrinsics ``K`` (3x3)."""
    Q = np.asarray(K, float).T @ np.asarray(C, float) @ np.asarray(K, float)
    Q = 0.5 * (Q + Q.T)
    w, V = np.linalg.eigh(Q)
    if (w > 0).sum() == 1:  # Two must be positive: the conic's sign is free.
        w, V = -w[::-1], V[:, ::-1]
    order = np.argsort(w)[::-1]  # l1 >= l2 > 0 > l3
    l1, l2, l3 = w[order]
    V = V[:, order]
    if not (l2 > 0 > l3):
        raise ValueError("not the image of a circle seen by this camera (the cone is degenerate)")
    x = np.sqrt((l1 - l2) / (l1 - l3))
    z = np.sqrt((l2 - l3) / (l1 - l3))
    normals = []
    for s in (1.0, -1.0):
        n = V @ np.array([s * x, 0.0, z])
        n /= np.linalg.norm(n)
        normals.append(-n if n[2] > 0 else n)
    return normals[0], normals[1]
