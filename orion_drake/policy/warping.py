"""Trajectory warping: the demo's keypoint trajectory moved to the new start
and goal (ORION Algorithms 3 and 4).

``P`` (T, K, 3): the target's K keypoints over the T frames of a demo step
(demo table frame). ``S`` (K, 3): where those keypoints are now (the demo's
first-frame keypoints mapped through the target's registration). ``G`` (K, 3):
where they must end (the demo's last-frame keypoints mapped through the
reference's registration, so the final target-reference relation is the
demo's). All in m.

- ``warp_translation`` (Algorithm 3): each keypoint's offset at the start and
  at the goal, blended along the motion's progress, so the warped trajectory
  starts at S and ends at G with the demo's shape in between.
- ``warp_rotation`` (Algorithm 4), for 6-DoF motions: the demo path is turned
  (Rodrigues, about the vertical) so that its start-to-goal direction is the new
  one and normalised to the new distance (heights kept: a lift stays a lift);
  then the boundary rotations (demo start to S, demo goal to G) are
  interpolated by SLERP along the motion.
- ``warp`` does both, rotation first.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RotationMatrix

from orion_drake.geometry import kabsch, slerp_quaternion


def motion_progress(P: np.ndarray) -> np.ndarray:
    """(T,) progress s in [0, 1] of a keypoint trajectory: the centroid's
    normalised arc length (time when the centroid does not move)."""
    c = P.mean(axis=1)
    steps = np.linalg.norm(np.diff(c, axis=0), axis=1)
    total = steps.sum()
    T = len(P)
    if T < 2:
        return np.zeros(T)
    if total < 1e-6:
        return np.linspace(0.0, 1.0, T)
    return np.concatenate([[0.0], np.cumsum(steps) / total])


def warp_translation(P: np.ndarray, S: np.ndarray, G: np.ndarray) -> np.ndarray:
    """Algorithm 3: P'_t = P_t + (1 - s_t) (S - P_0) + s_t (G - P_T-1)."""
    s = motion_progress(P)[:, None, None]
    return P + (1.0 - s) * (S - P[0])[None] + s * (G - P[-1])[None]


def _rodrigues(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The rotation matrix turning unit vector a onto unit vector b (Rodrigues)."""
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if np.linalg.norm(v) < 1e-9:
        if c > 0:
            return np.eye(3)
        axis = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(a, [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def slerp(R0: np.ndarray, R1: np.ndarray, s: float) -> np.ndarray:
    """Spherical interpolation between rotation matrices."""
    q = slerp_quaternion(RotationMatrix(R0).ToQuaternion(), RotationMatrix(R1).ToQuaternion(), s)
    return RotationMatrix(q).matrix()


def warp_rotation(P: np.ndarray, S: np.ndarray, G: np.ndarray,
                  max_scale: float = 4.0, min_travel: float = 0.01) -> np.ndarray:
    """Algorithm 4: turn and normalise the demo path towards the new goal,
    then blend the boundary rotations by SLERP (see the module docstring).
    Below ``min_travel`` (m) of horizontal start-to-goal distance, in the
    demo or the scene, the path is not turned."""
    c = P.mean(axis=1)                      # (T, 3) demo centroids
    d = c[-1] - c[0]
    d_new = G.mean(axis=0) - S.mean(axis=0)
    R_align = np.eye(3)
    scale = 1.0
    h, h_new = d[:2], d_new[:2]
    if np.linalg.norm(h) > min_travel and np.linalg.norm(h_new) > min_travel:
        R_align = _rodrigues(np.r_[h / np.linalg.norm(h), 0.0], np.r_[h_new / np.linalg.norm(h_new), 0.0])
        scale = float(np.clip(np.linalg.norm(h_new) / np.linalg.norm(h), 1 / max_scale, max_scale))
    # The path turned about the start centroid, horizontal travel normalised.
    rel = (c - c[0]) @ R_align.T
    rel[:, :2] *= scale
    centres = S.mean(axis=0) + rel
    Q = (P - c[:, None]) @ R_align.T + centres[:, None]
    # Boundary rotations: the turned demo start onto S, the turned demo goal onto G.
    R_start = kabsch(Q[0] - Q[0].mean(axis=0), S - S.mean(axis=0)).rotation().matrix()
    R_goal = kabsch(Q[-1] - Q[-1].mean(axis=0), G - G.mean(axis=0)).rotation().matrix()
    s = motion_progress(P)
    out = np.empty_like(Q)
    for t in range(len(Q)):
        R = slerp(R_start, R_goal, float(s[t]))
        m = Q[t].mean(axis=0)
        out[t] = (Q[t] - m) @ R.T + m
    return out


def warp(P: np.ndarray, S: np.ndarray, G: np.ndarray, rotation: bool = True,
         min_travel: float = 0.01) -> np.ndarray:
    """The warped keypoint trajectory (T, K, 3): starts at S, ends at G
    (``rotation``: Algorithm 4 first, with ``min_travel`` as there)."""
    P = np.asarray(P, float)
    if rotation:
        P = warp_rotation(P, S, G, min_travel=min_travel)
    return warp_translation(P, S, G)
