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

import dataclasses as dc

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


def ellipse_of_mask(mask: np.ndarray, rim_fraction: float | None = None
                    ) -> tuple[tuple[float, float], tuple[float, float], float] | None:
    """(centre, axes, angle) of the ellipse fitted (``cv2.fitEllipse``) to
    the outer contour of a (H, W) bool mask's largest region; None when it
    has fewer than 5 contour points. ``rim_fraction``: refit to the contour
    points above the first fit's centre row plus that fraction of its
    half minor axis (the far rim of a thick disc, whose near edge in the
    image is the bottom of its side: the whole outline is too tall)."""
    m = np.ascontiguousarray(mask, dtype=np.uint8)
    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return None
    contour = max(contours, key=cv2.contourArea)
    if len(contour) < 5:
        return None
    (u, v), (a, b), angle = cv2.fitEllipse(contour)
    if rim_fraction is not None:
        points = contour[:, 0, :].astype(np.float32)
        upper = points[points[:, 1] <= v + rim_fraction * 0.5 * min(a, b)]
        if len(upper) >= 5:
            (u, v), (a, b), angle = cv2.fitEllipse(upper)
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


def ellipse_iou(mask: np.ndarray, ellipse) -> float:
    """Intersection over union of a (H, W) bool mask and the filled ``ellipse``
    ((centre, axes, angle) as ``ellipse_of_mask`` gives): about 1 for a disc
    seen at any angle, about 0.8 for a box's outline."""
    fill = np.zeros(mask.shape[:2], np.uint8)
    (u, v), (a, b), angle = ellipse
    cv2.ellipse(fill, ((float(u), float(v)), (float(a), float(b)), float(angle)), 1, -1)
    fill = fill.astype(bool)
    union = (fill | mask).sum()
    return float((fill & mask).sum() / union) if union else 0.0


@dc.dataclass(frozen=True)
class DiscNormal:
    """The table's normal from the flat round objects on it."""

    normal_C: np.ndarray
    """(3,) unit normal of the table in the camera frame, pointing up (away
    from the table, towards the camera)."""
    discs: list[int]
    """Indices of the masks taken for discs."""
    spread_deg: float
    """Largest angle between one disc's normal and the mean (0 with one disc),
    deg: a floor under the estimate's uncertainty."""


def table_normal_from_discs(masks: list[np.ndarray], K: np.ndarray,
                            min_iou: float = 0.97,
                            rim_fraction: float | None = 0.0) -> DiscNormal | None:
    """The table's normal from the masks (first frame, (H, W) bool) of flat
    round objects standing on it: those whose outline an ellipse fits to
    ``min_iou`` or better (a plate, a coaster; a mug's or a box's outline is
    no ellipse). Of each disc's two candidate normals the one pointing up in
    the image (-y of the camera) is taken: the camera sees the table from
    above and is not upside down. The normal comes from the ellipse of the
    outline's far half (``rim_fraction``, as ``ellipse_of_mask``; None: the
    whole outline), the top rim's edge: the near half is the bottom of the
    disc's side. The discs' normals are averaged, weighted by their areas in
    the image. None when no mask is a disc."""
    normals, weights, taken = [], [], []
    for i, mask in enumerate(masks):
        ellipse = ellipse_of_mask(mask)
        if ellipse is None or ellipse_iou(mask, ellipse) < min_iou:
            continue
        if rim_fraction is not None:
            ellipse = ellipse_of_mask(mask, rim_fraction)
        try:
            n1, n2 = circle_plane_normals(ellipse_conic(*ellipse), K)
        except ValueError:
            continue
        normals.append(n1 if n1[1] < n2[1] else n2)
        weights.append(float(mask.sum()))
        taken.append(i)
    if not normals:
        return None
    mean = np.average(np.array(normals), axis=0, weights=weights)
    mean /= np.linalg.norm(mean)
    spread = max(float(np.degrees(np.arccos(np.clip(n @ mean, -1.0, 1.0)))) for n in normals)
    return DiscNormal(mean, taken, spread)
