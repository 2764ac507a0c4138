"""Geometry helpers: camera poses, back-projection, rigid transforms.

Monogram notation: X_WC is the pose of frame C in frame W, p_CQ the position of
point Q in frame C. Camera frames follow the OpenCV/Drake convention: +z
forward, +x right, +y down. Units: metres, radians, pixels.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix


def look_at(p_WC: np.ndarray, p_WT: np.ndarray, up_W=(0.0, 0.0, 1.0)) -> RigidTransform:
    """Pose X_WC of a camera at ``p_WC`` whose optical axis points at ``p_WT``,
    with image "up" as close to ``up_W`` as possible."""
    p_WC = np.asarray(p_WC, float)
    z = np.asarray(p_WT, float) - p_WC
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up_W, float))
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: the view direction is parallel to 'up'")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return RigidTransform(RotationMatrix(np.column_stack([x, y, z])), p_WC)
