"""Keyframes by kernel changepoint detection on keypoint velocity statistics
(``ruptures.KernelCPD`` with an rbf kernel), as the ORION paper and its
authors' code do.

The signal has one column per object: the mean speed of the object's
keypoints, frame to frame (m/s with depth, px/s RGB-only), lightly smoothed.

The changepoints cut the video into segments; each segment is "still" or "the
motion of object k". A keyframe is kept where that label changes (a target
leaves its support, or comes to rest on its reference): changepoints inside one
continuous motion (a person speeding up and slowing down while carrying) are
dropped. Each kept keyframe is then moved to where the motion really starts or
ends: the first (last) frame whose speed exceeds ``ONSET_FRACTION`` of that
motion's peak.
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
MOVING_FRACTION = 0.15
"""A segment is the motion of an object whose mean speed there exceeds this
fraction of the signal's peak."""
ONSET_FRACTION = 0.06
"""Motion starts (ends) where the speed crosses this fraction of its peak."""
REFINE_WINDOW = 12
"""Frames around a changepoint searched for the start or end of the motion."""


@dc.dataclass
class KeyframeResult:
    keyframes: list[int]
    signal: np.ndarray
    """(T, n_objects) the velocity statistic that was segmented."""


def velocity_signal(positions: np.ndarray, object_index: np.ndarray, fps: float,
                    smooth: int = 3, statistic: str = "mean") -> np.ndarray:
    """(T, n_objects): per object, the mean keypoint speed from frame t-1 to t
    (row 0 is 0), smoothed by a centred moving average of ``smooth`` frames.
    ``positions``: (T, N, D) keypoint positions (D = 3 in m, or 2 in px).
    ``statistic``: ``mean``, or ``median`` (a few keypoints dragged off the
    object by the hand do not move it)."""
    T = positions.shape[0]
    n_obj = int(object_index.max()) + 1
    step = np.zeros((T, positions.shape[1]))
    step[1:] = np.linalg.norm(np.diff(positions, axis=0), axis=2) * fps
    reduce = {"mean": np.mean, "median": np.median}[statistic]
    signal = np.stack([reduce(step[:, object_index == k], axis=1) for k in range(n_obj)], axis=1)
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


def motion_keyframes(signal: np.ndarray, changepoints: list[int],
                     jitter_share: float = 0.0) -> list[int]:
    """Keyframes where the segments' motion label changes, refined to the
    start and end of each motion (see the module docstring). A motion's end
    leaves out the last bursts above the onset threshold whose travel (the
    signal's sum over the burst) is under ``jitter_share`` of the motion's
    (a hand letting go shakes the object a little; 0: none left out)."""
    T, n = signal.shape
    peak = float(signal.max()) if signal.size else 0.0
    if peak <= 0:
        return []
    bounds = [0] + sorted(changepoints) + [T]
    labels = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        means = signal[a:b].mean(axis=0)
        k = int(np.argmax(means))
        labels.append(k if means[k] > MOVING_FRACTION * peak else -1)
    keyframes = []
    for i in range(1, len(labels)):
        if labels[i] == labels[i - 1]:
            continue
        c = bounds[i]
        if labels[i] >= 0:  # Motion of labels[i] starts near c.
            k = labels[i]
            end = next((bounds[j + 1] for j in range(i, len(labels)) if labels[j] != k), T)
            thr = ONSET_FRACTION * signal[c:end, k].max()
            lo = max(1, c - REFINE_WINDOW)
            above = np.nonzero(signal[lo:min(T, c + REFINE_WINDOW), k] > thr)[0]
            keyframes.append(int(lo + above[0]) if len(above) else c)
        if labels[i - 1] >= 0:  # Motion of labels[i - 1] ends near c.
            k = labels[i - 1]
            start = next((bounds[j] for j in range(i - 1, -1, -1) if labels[j] != k), 0)
            thr = ONSET_FRACTION * signal[start:c, k].max()
            hi = min(T, c + REFINE_WINDOW)
            lo = max(0, c - REFINE_WINDOW)
            above = np.nonzero(signal[lo:hi, k] > thr)[0]
            if len(above) and jitter_share > 0:
                above = _without_trailing_jitter(signal[:, k], lo + above, start,
                                                 jitter_share) - lo
            keyframes.append(int(lo + above[-1] + 1) if len(above) else c)
    return sorted(set(min(T - 1, f) for f in keyframes))


def _without_trailing_jitter(speed: np.ndarray, frames: np.ndarray, start: int,
                             share: float) -> np.ndarray:
    """``frames`` (sorted, above the onset threshold near a motion's end)
    less their trailing runs of consecutive frames whose summed ``speed`` is
    under ``share`` of the motion's summed speed from ``start`` to that run;
    the first run is always kept."""
    runs = np.split(frames, np.nonzero(np.diff(frames) > 1)[0] + 1)
    while len(runs) > 1:
        last = runs[-1]
        if speed[last].sum() >= share * speed[start:last[0]].sum():
            break
        runs.pop()
    return np.concatenate(runs)
