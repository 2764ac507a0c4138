"""The hand, found from the video itself: skin-coloured pixels that stand above
the table and belong to no object. The grasp node is the hand point nearest to
the object it holds; the grip is closed while the hand touches an object that
moves with it."""

from __future__ import annotations

import dataclasses as dc

import cv2
import numpy as np

from orion_drake.geometry import depth_to_points
from orion_drake.perception.objects import chromaticity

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
class ObjectColours:
    """Skin-test colours that belong to the objects, not to a hand: an orange
    part or a yellow rim in shade passes the skin test, and once it has moved
    from where it stood it would be taken for the hand.

    The table holds the chromaticity bins that hold at least ``min_share``
    (and ``min_count``) of an object's first-frame skin-test pixels, spread
    by ``spread``, less the hand's own colours: within ``hand_sigmas``
    robust standard deviations (median and MAD, at least ``min_sigma``) of
    ``hand_colours``, pixels that are mostly the hand. A colour that both
    the hand and an object have stays the hand's, as without this filter."""

    table: np.ndarray
    """(B, B) bool over (r, g) chromaticity bins of ``bin`` each."""
    bin: float = 0.005

    @classmethod
    def from_frame(cls, rgb: np.ndarray, object_masks, hand_colours: np.ndarray,
                   spread: float = 0.01, bin: float = 0.005, min_count: int = 3,
                   min_share: float = 0.005, hand_sigmas: float = 3.0,
                   min_sigma: float = 0.01) -> "ObjectColours":
        """``rgb``: the first frame (H, W, 3) uint8; ``object_masks``: the
        objects' first-frame masks; ``hand_colours``: (N, 3) uint8 colours
        of pixels that are mostly the hand's (a moved object's among them)."""
        n = int(round(1.0 / bin))
        skin = skin_mask(rgb)
        table = np.zeros((n, n), bool)
        for m in object_masks:
            colours = rgb[skin & m]
            if len(colours) == 0:
                continue
            # An object's own colours, not the blend of its edge pixels with
            # what is behind: bins that hold a share of its pixels.
            ij = _bins(colours, bin, n)
            count = np.zeros((n, n), int)
            np.add.at(count, (ij[:, 0], ij[:, 1]), 1)
            table |= count >= max(min_count, min_share * len(ij))
        r = int(np.ceil(spread / bin))
        table = cv2.dilate(table.astype(np.uint8), np.ones((2 * r + 1, 2 * r + 1), np.uint8)) > 0
        hand = np.asarray(hand_colours).reshape(-1, 3)
        if len(hand) < 50:
            return cls(np.zeros((n, n), bool), bin)  # The hand unseen: no filter.
        rg = chromaticity(hand, eps=1.0)
        centre = np.median(rg, axis=0)
        sigma = np.maximum(1.4826 * np.median(np.abs(rg - centre), axis=0), min_sigma)
        c = (np.arange(n) + 0.5) * bin
        handlike = (((c[:, None] - centre[0]) / sigma[0]) ** 2
                    + ((c[None, :] - centre[1]) / sigma[1]) ** 2) <= hand_sigmas ** 2
        return cls(table & ~handlike, bin)

    def mask(self, rgb: np.ndarray) -> np.ndarray:
        """(H, W) bool: pixels of one of the objects' skin-chroma colours."""
        n = self.table.shape[0]
        ij = _bins(rgb.reshape(-1, 3), self.bin, n)
        return self.table[ij[:, 0], ij[:, 1]].reshape(rgb.shape[:2])


def _bins(rgb: np.ndarray, bin: float, n: int) -> np.ndarray:
    return np.clip((chromaticity(rgb, eps=1.0) / bin).astype(int), 0, n - 1)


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
