"""The heading of a flat object from the pattern on its top: a divided
plate's rib, a board's stripe. An RGB-only plan has no 3D shape of such an
object (its first-frame mask lifted onto the plane of its top), so the
registration of shapes cannot turn it; the dark or coloured marks on its top
can.

Both clouds (the plan's, in the plan's table frame; the robot's, in the
world frame; z up in both) are reduced to their pattern: the points of the
top's inner part (``inner_radius`` of the footprint's radius: the rim's
shaded side, which the camera's view decides, left out) whose brightness
(relative to the cloud's median) or chromaticity stands out from the
cloud's median. The two patterns, each in its footprint's coordinates
(centred, divided by its radius: the plan's scale and the instance's size
do not matter), are laid on each other by a sweep over yaw, scored by their
symmetric mean nearest distance. The heading is refused (None) where either
pattern is too small or too large a share of the top, where the best fit is
poor, or where another yaw fits nearly as well (a symmetric pattern).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from orion_drake.policy.config import PatternHeadingConfig
from orion_drake.policy.placement import footprint


def is_flat(points_W: np.ndarray, config: PatternHeadingConfig) -> bool:
    """Whether a cloud (N, 3, z up, m) spans at most ``max_height``
    (2nd-98th percentile of z)."""
    z = np.asarray(points_W, float)[:, 2]
    return len(z) > 0 and float(np.percentile(z, 98) - np.percentile(z, 2)) <= config.max_height


def pattern(points_W: np.ndarray, colors: np.ndarray, config: PatternHeadingConfig
            ) -> np.ndarray | None:
    """(M, 2) the pattern's points in footprint coordinates (x-y relative to
    the footprint's middle, divided by its radius); None where it holds
    less than ``min_share`` or more than ``max_share`` of the inner points."""
    P = np.asarray(points_W, float)
    C = np.asarray(colors, float)
    centre, radius = footprint(P)
    if radius <= 0:
        return None
    q = (P[:, :2] - centre) / radius
    inner = np.linalg.norm(q, axis=1) <= config.inner_radius
    if inner.sum() < 20:
        return None
    q, C = q[inner], C[inner]
    brightness = C.sum(axis=1)
    chroma = C[:, :2] / np.maximum(brightness, 1e-6)[:, None]
    median_b = max(float(np.median(brightness)), 1e-6)
    marked = (np.abs(brightness / median_b - 1.0) > config.brightness_contrast) | \
        (np.linalg.norm(chroma - np.median(chroma, axis=0), axis=1) > config.chroma_contrast)
    share = float(marked.mean())
    if not config.min_share <= share <= config.max_share:
        return None
    return q[marked]


def _fit(a: np.ndarray, b_tree: cKDTree, b: np.ndarray, yaw: float) -> float:
    """The symmetric mean nearest distance of pattern ``a`` turned by ``yaw`` and ``b``."""
    c, s = np.cos(yaw), np.sin(yaw)
    a_turned = a @ np.array([[c, s], [-s, c]])
    there = b_tree.query(a_turned)[0].mean()
    back = cKDTree(a_turned).query(b)[0].mean()
    return 0.5 * float(there + back)


def pattern_yaw(plan_points_W: np.ndarray, plan_colors: np.ndarray,
                seen_points_W: np.ndarray, seen_colors: np.ndarray,
                config: PatternHeadingConfig | None = None) -> float | None:
    """The yaw (rad, about z) that turns the plan's flat object onto the
    observed one, from the patterns on their tops (module docstring); None
    where either is not flat or the patterns do not decide it."""
    config = config or PatternHeadingConfig()
    if not (is_flat(plan_points_W, config) and is_flat(seen_points_W, config)):
        return None
    a = pattern(plan_points_W, plan_colors, config)
    b = pattern(seen_points_W, seen_colors, config)
    if a is None or b is None:
        return None
    tree = cKDTree(b)
    yaws = np.radians(np.arange(0.0, 360.0, config.yaw_step_deg))
    cost = np.array([_fit(a, tree, b, y) for y in yaws])
    best = int(np.argmin(cost))
    if cost[best] > config.max_distance:
        return None
    apart = np.abs((yaws - yaws[best] + np.pi) % (2 * np.pi) - np.pi) >= np.radians(config.separation_deg)
    if apart.any() and cost[apart].min() < config.ambiguity_ratio * cost[best]:
        return None
    return float(yaws[best])
