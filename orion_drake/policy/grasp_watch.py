"""Whether a step's target is still where the step planned to grasp it.

The robot camera is fixed, so where nothing moved its depth image stays as
it was. At the decision the sequencer keeps some pixels of the target's mask
(``watch_pixels``: eroded, so that edge pixels, which flicker between the
object and what lies behind it, are left out) and their depths; when the
arm has reached the pre-grasp pose it looks at them again
(``moved_share``). A pixel now seen farther than before by more than the
tolerance shows what was behind the target: it has gone. A pixel seen nearer
is left out (the arm over the target hides it); one without depth too.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from scipy.ndimage import binary_erosion

from orion_drake.policy.config import GraspWatchConfig


@dc.dataclass(frozen=True)
class WatchedTarget:
    """Pixels of a target's mask (row ``v``, column ``u``) and their depths
    (m) at the decision, and the tolerance (m) a depth may change by."""

    target: str
    v: np.ndarray
    u: np.ndarray
    depth: np.ndarray
    tolerance: float


def watch_pixels(mask: np.ndarray, config: GraspWatchConfig) -> tuple[np.ndarray, np.ndarray]:
    """(v, u): up to ``config.max_pixels`` pixels of ``mask`` (H, W bool)
    eroded by ``config.erode_px``, evenly spread over it."""
    core = binary_erosion(np.asarray(mask, bool), iterations=config.erode_px) \
        if config.erode_px > 0 else np.asarray(mask, bool)
    v, u = np.nonzero(core)
    step = max(1, int(np.ceil(len(v) / config.max_pixels)))
    return v[::step], u[::step]


def watch_target(target: str, mask: np.ndarray, depth: np.ndarray, table_noise: float,
                 config: GraspWatchConfig) -> WatchedTarget | None:
    """The target's watched pixels in ``depth`` (H, W, m) at the decision; the
    tolerance is ``config.tolerance`` or ``config.noise_factor`` times the
    measured depth noise ``table_noise`` (m), whichever is larger. None when
    fewer than ``config.min_pixels`` of them have depth."""
    v, u = watch_pixels(mask, config)
    z = depth[v, u]
    valid = np.isfinite(z) & (z > 0)
    if valid.sum() < config.min_pixels:
        return None
    tolerance = max(config.tolerance, config.noise_factor * float(table_noise))
    return WatchedTarget(target, v[valid], u[valid], z[valid], tolerance)


def moved_share(watched: WatchedTarget, depth: np.ndarray) -> tuple[float, int]:
    """(share of the watched pixels seen now that see farther than at the
    decision by more than the tolerance, how many are seen now: with depth
    and not nearer than the tolerance)."""
    d = depth[watched.v, watched.u]
    valid = np.isfinite(d) & (d > 0)
    farther = valid & (d > watched.depth + watched.tolerance)
    seen = valid & (d >= watched.depth - watched.tolerance)
    count = int(seen.sum())
    return (float(farther.sum()) / count if count else 0.0), count


def target_gone(watched: WatchedTarget, depth: np.ndarray,
                config: GraspWatchConfig) -> tuple[bool, float, int]:
    """(whether the target left its place, the share of its seen pixels that
    see farther, how many are seen): gone when at least ``config.min_pixels``
    are seen and at least ``config.moved_share`` of them see farther."""
    share, count = moved_share(watched, depth)
    return count >= config.min_pixels and share >= config.moved_share, share, count
