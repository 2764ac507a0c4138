"""Keyframes by kernel changepoint detection on keypoint velocity statistics
(``ruptures.KernelCPD`` with an rbf kernel), as the ORION paper and its
authors' code do.

The signal has one column per object: the mean speed of the object's
keypoints, frame to frame (m/s with depth, px/s RGB-only), lightly smoothed.
Each changepoint is a keyframe: the frame where the motion of the objects
changes (a target leaves its support, comes to rest on its reference).
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import ruptures as rpt

DEFAULT_PENALTY = 3.0
"""``pen`` of KernelCPD.predict on the normalised signal; chosen on synthesized
validation demos (benchmarks/plan_accuracy.py, seeds 100-102 of every setting)."""
DEFAULT_MIN_SIZE = 5
"""Smallest number of frames between two changepoints."""


@dc.dataclass
class KeyframeResult:
    keyframes: list[int]
    signal: np.ndarray
    """(T, n_objects) the velocity statistic that was segmented."""


def velocity_signal(positions: np.ndarray, object_index: np.ndarray, fps: float,
                    smooth: int = 3) -> np.ndarray:
    """(T, n_objects): per object, the mean keypoint speed from frame t-1 to t
    (row 0 is 0), smoothed by a centred moving average of ``smooth`` frames.
    ``positions``: (T, N, D) keypoint positions (D = 3 in m, or 2 in px)."""
    T = positions.shape[0]
    n_obj = int(object_index.max()) + 1
    step = np.zeros((T, positions.shape[1]))
    step[1:] = np.linalg.norm(np.diff(positions, axis=0), axis=2) * fps
    signal = np.stack([step[:, object_index == k].mean(axis=1) for k in range(n_obj)], axis=1)
    if smooth > 1:
        kernel = np.ones(smooth) / smooth
        signal = np.stack([np.convolve(np.pad(c, smooth // 2, mode="edge"), kernel, mode="valid")
                           for c in signal.T], axis=1)
    return signal


def detect_keyframes(signal: np.ndarray, penalty: float = DEFAULT_PENALTY,
                     min_size: int = DEFAULT_MIN_SIZE) -> list[int]:
    """Changepoints of ``signal`` (T, d) by KernelCPD(kernel="rbf").

    The signal is scaled by its largest value so that the penalty does not
    depend on units (m/s or px/s) or on how fast the person moved."""
    T = len(signal)
    if T < 2 * min_size + 1:
        return []
    scale = float(np.max(np.abs(signal)))
    if scale <= 0:
        return []
    x = signal / scale
    algo = rpt.KernelCPD(kernel="rbf", min_size=min_size).fit(x)
    breakpoints = algo.predict(pen=penalty)
    return [int(b) for b in breakpoints[:-1]]
