"""The hand, found from the video itself: skin-coloured pixels that stand above
the table and belong to no object. The grasp node is the hand point nearest to
the object it holds; the grip is closed while the hand touches an object that
moves with it."""

from __future__ import annotations

import dataclasses as dc

import cv2
import numpy as np

from orion_drake.geometry import depth_to_points

# Skin in YCrCb (a classic, illumination-tolerant chroma box).
CR_RANGE = (135, 180)
CB_RANGE = (80, 135)


def skin_mask(rgb: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels of skin chroma (also true of some wood and cork)."""
    ycrcb = cv2.cvtColor(rgb, cv2.COLOR_RGB2YCrCb)
    y, cr, cb = ycrcb[..., 0], ycrcb[..., 1], ycrcb[..., 2]
    return ((cr >= CR_RANGE[0]) & (cr <= CR_RANGE[1]) & (cb >= CB_RANGE[0]) & (cb <= CB_RANGE[1])
            & (y > 40))


@dc.dataclass
class HandObservation:
    points_C: np.ndarray
    """(N, 3) hand surface points in the camera frame, m (empty if none seen)."""
    mask: np.ndarray
    """(H, W) bool hand pixels."""


def observe_hand(rgb: np.ndarray, depth: np.ndarray, K: np.ndarray, plane, object_masks,
                 min_height: float = 0.012, min_pixels: int = 150,
                 stride: int = 1) -> HandObservation:
    """The hand in one RGB-D frame: skin pixels at least ``min_height`` above
    the table and outside the objects' masks (every ``stride`` pixels)."""
    mask = skin_mask(rgb) & (depth > 0)
    for m in object_masks:
        mask &= ~m
    mask = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8)) > 0
    min_pixels = max(1, min_pixels // (stride * stride))
    p_C, vu = depth_to_points(depth, K, mask, stride=stride)
    if len(p_C):
        above = plane.heights(p_C) > min_height
        p_C, vu = p_C[above], vu[above]
    mask = np.zeros(depth.shape, bool)
    mask[vu[:, 0], vu[:, 1]] = True
    if mask.sum() < min_pixels:
        return HandObservation(np.zeros((0, 3)), np.zeros(depth.shape, bool))
    return HandObservation(p_C, mask)


def contact_point(hand_points: np.ndarray, object_points: np.ndarray) -> tuple[np.ndarray | None, float]:
    """The hand point nearest to the object and its distance (m)."""
    if len(hand_points) == 0 or len(object_points) == 0:
        return None, float("inf")
    from scipy.spatial import cKDTree

    d, _ = cKDTree(object_points).query(hand_points, k=1)
    i = int(np.argmin(d))
    return hand_points[i], float(d[i])
