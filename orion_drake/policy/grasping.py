"""A top-down parallel-jaw grasp on the observed target, placed where the
person's hand held it.

The demo's grasp node (the hand's contact point) is mapped into the scene
through the target's registration. The grasp is then fitted to the observed
cloud (with the registered demo cloud, seen from another side, filling in):

- the object's vertical axis from a RANSAC circle fit of its horizontal
  section (cylinders: mugs, cans, pots), else the centre of the smallest
  rectangle around its top where that is flat and rectangular, or around that
  section (boxes). The camera sees all of a top, only two of the sides: a
  square block's two sides also lie on a wide circle;
- the height: the mapped contact height, kept between ``top - max_depth`` and
  ``top - min_depth`` so the finger pads hold the object below its rim;
- the closing direction: of the yaws whose jaw slab holds the object within
  the opening (a mug's handle does not fit: the fingers close across the
  body) and whose fingers come down through space the camera sees to be free
  (a handle hidden behind the mug is where the camera cannot see), the one
  whose palm axis is nearest to the radial direction from the robot base
  (comfortable for the wrist).

Frames: W world (table z = 0), G the tool frame (z_G down to the object,
fingers closing along y_G).
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from orion_drake.errors import OrionError
from orion_drake.geometry import circle_fit
from orion_drake.policy.config import GraspConfig


class GraspError(OrionError):
    """No top-down grasp fits the observed object."""


@dc.dataclass
class Grasp:
    X_WG: RigidTransform
    width: float
    """Object width between the jaws, m."""
    centre_method: str
    alternatives: tuple[Grasp, ...] = ()
    """Other grasps as good (a box's other pair of faces), for a step with
    no joint plan with this one."""


def _flat_top(pts: np.ndarray, top: float, config: GraspConfig):
    """The object's top surface when it is flat (``config.flat_top_cover``):
    (cv2's smallest rectangle ((cx, cy), (w, h), angle) around it, the
    fraction of that rectangle its convex hull fills), else None."""
    import cv2

    cap = pts[pts[:, 2] > top - config.flat_top_depth][:, :2].astype(np.float32)
    if len(cap) < 20:
        return None
    rect = cv2.minAreaRect(cap)
    _, (w, h), _ = cv2.minAreaRect(pts[:, :2].astype(np.float32))
    area = rect[1][0] * rect[1][1]
    if area < config.flat_top_cover * w * h or area <= 0:
        return None
    return rect, float(cv2.contourArea(cv2.convexHull(cap)) / area)


def _finger_samples(c: np.ndarray, x: np.ndarray, y: np.ndarray, z: float, top: float) -> np.ndarray:
    """Points (W) of the two finger volumes at the grasp: 4.0-5.2 cm either side
    of the centre along the closing direction, +-1 cm along the palm axis, from
    the tool height to the object's top."""
    out = []
    for side in (-1.0, 1.0):
        for a in np.linspace(0.041, 0.051, 3):
            for b in np.linspace(-0.01, 0.01, 3):
                for h in np.linspace(z, max(z, top), 4):
                    xy = c + side * a * y + b * x
                    out.append([xy[0], xy[1], h])
    return np.array(out)


def _grasp_centre(pts: np.ndarray, union: np.ndarray, top: float,
                  contact_W: np.ndarray | None, config: GraspConfig, seed: int):
    """(the object's vertical axis in xy (W, m) or None, how it was found):
    a box's flat top, a cylinder's circle, a box's seen section, else the
    hand contact (None: centre on the object near it), else the footprint."""
    band = union[(union[:, 2] > 0.3 * top) & (union[:, 2] < 0.9 * top)]
    fit = circle_fit(band[:, :2], np.random.default_rng(seed))
    flat = _flat_top(pts, top, config)
    rectangle = False
    if flat is not None:
        (flat_centre, flat_size, _), fill = flat
        wider = fit is not None and config.cylinder_top_ratio * fit[1] > 0.25 * sum(flat_size)
        rectangle = fill >= config.square_top_fill or wider
    if rectangle:
        # A box's flat top (all of it seen, unlike its sides), or a circle
        # wider than the top: the seen sides of a box laid on a wide circle.
        return np.array(flat_centre, float), "rectangle"
    if fit is not None and fit[2] > config.cylinder_inliers:
        return fit[0], "circle"
    if np.count_nonzero(own := (pts[:, 2] > 0.3 * top) & (pts[:, 2] < 0.9 * top)) >= 10:
        # A box: the centre of the smallest rectangle around its seen section.
        import cv2

        (cx, cy), _, _ = cv2.minAreaRect(pts[own, :2].astype(np.float32))
        return np.array([cx, cy], float), "rectangle"
    if contact_W is not None:
        return None, "contact"
    return union[:, :2].mean(axis=0), "footprint"


def plan_grasp(points_W: np.ndarray, contact_W: np.ndarray | None, p_WBase: np.ndarray,
               extra_points_W: np.ndarray | None = None,
               config: GraspConfig | None = None, seed: int = 0,
               seen_free=None) -> Grasp:
    """The grasp on an object seen as ``points_W`` (N, 3); ``contact_W``: the
    mapped hand contact point (or None); ``extra_points_W``: the registered
    demo cloud; ``p_WBase``: the robot base position (for the wrist's yaw);
    ``seen_free(points_W) -> (N,) bool``: whether the camera sees each point as
    free space (None: all space counts as free). Of the closing directions
    that fit, fingers in seen free space first; for a box, then one across
    its narrowest extent (``config.narrowest``: two opposite faces, not the
    corners); then the palm axis nearest the direction from the base. The
    grasp's ``alternatives``: a box's other pair of faces, when it fits."""
    config = config or GraspConfig()
    pts = np.asarray(points_W, float)
    if len(pts) < 10:
        raise GraspError(f"too few points on the target to grasp ({len(pts)})")
    union = pts if extra_points_W is None else np.vstack([pts, extra_points_W])
    top = float(np.percentile(pts[:, 2], 98))
    z_lo = max(top - config.max_depth, 0.5 * top)
    z_hi = max(top - config.min_depth, 0.5 * top)
    z = float(np.clip(contact_W[2], z_lo, z_hi)) if contact_W is not None else z_hi

    centre, method = _grasp_centre(pts, union, top, contact_W, config, seed)
    radial = centre - p_WBase[:2] if centre is not None else contact_W[:2] - p_WBase[:2]
    radial_yaw = float(np.arctan2(radial[1], radial[0]))
    upper = pts[pts[:, 2] > z - 0.005]
    found = [c for c in (_closing(yaw, upper, centre, method, contact_W, z, top, radial_yaw,
                                  config, seen_free)
                         for yaw in radial_yaw + np.pi * np.arange(config.yaw_samples)
                         / config.yaw_samples) if c is not None]
    if not found:
        raise GraspError("no top-down grasp fits the target within the gripper's opening")
    (best_rank, best), *rest = _ranked(found, method == "rectangle" and config.narrowest, config)
    others = [c for rank, c in rest
              if rank[:2] == best_rank[:2] and np.degrees(_apart(c.yaw, best.yaw)) >= 60.0]
    return dc.replace(_grasp_of(best, radial, z, method),
                      alternatives=tuple(_grasp_of(c, radial, z, method) for c in others[:1]))


@dc.dataclass
class _Closing:
    """One closing direction that fits: the palm axis's yaw (rad, W), the
    jaws' centre (xy, W m), the width between them (m), whether the fingers
    come down where the camera cannot see, and the palm axis's angle from
    the radial direction (rad)."""

    yaw: float
    centre: np.ndarray
    width: float
    hidden: bool
    off: float


def _closing(yaw: float, upper: np.ndarray, centre: np.ndarray | None, method: str,
             contact_W: np.ndarray | None, z: float, top: float, radial_yaw: float,
             config: GraspConfig, seen_free) -> _Closing | None:
    """The jaws closing across the object with the palm axis at ``yaw``
    (``upper``: its points from the grasp height up), or None when they do
    not fit (wider than the opening, something where a finger comes down)."""
    limit = config.max_opening - 2 * config.jaw_clearance
    x = np.array([np.cos(yaw), np.sin(yaw)])
    y = np.array([-x[1], x[0]])                         # closing direction
    c = centre
    if c is None:  # Centre the jaws on the object near the contact point.
        rel = upper[:, :2] - contact_W[:2]
        slab = upper[np.abs(rel @ x) < config.finger_half_width]
        if len(slab) < 5:
            return None
        s = slab[:, :2] @ y
        c = contact_W[:2] + (0.5 * (s.min() + s.max()) - contact_W[:2] @ y) * y
    rel = upper[:, :2] - c
    slab = np.abs(rel @ x) < config.finger_half_width
    if slab.sum() < 5:
        return None
    s = rel[slab] @ y
    if method == "rectangle":  # Centre the jaws on the box's extent.
        c = c + 0.5 * (s.max() + s.min()) * y
        s = s - 0.5 * (s.max() + s.min())
    width = float(2 * np.max(np.abs(s)))
    if width > limit:
        return None
    # Nothing seen where the fingers come down (what the camera cannot
    # see is judged by the free-space test below).
    rel_u = upper[:, :2] - c
    s_u = np.abs(rel_u @ y)[np.abs(rel_u @ x) < config.finger_half_width]
    if np.count_nonzero((s_u > limit / 2 + 0.002) & (s_u < config.max_opening / 2 + 0.02)) > 3:
        return None
    hidden = 0.0
    if seen_free is not None:
        hidden = 1.0 - float(np.mean(seen_free(_finger_samples(c, x, y, z, top))))
    return _Closing(yaw, c, width, hidden > config.hidden_tolerance, _apart(yaw, radial_yaw))


def _ranked(found: list[_Closing], narrowest: bool,
            config: GraspConfig) -> list[tuple[tuple, _Closing]]:
    """(rank, closing) pairs, best first: fingers in seen free space; with
    ``narrowest``, within ``config.narrowest_tolerance`` of the narrowest
    width; the palm axis nearest the radial direction (either sign); the
    narrower."""
    seen = [c.width for c in found if not c.hidden] or [c.width for c in found]
    least = min(seen)
    ranks = [(c.hidden, narrowest and c.width > least + config.narrowest_tolerance, c.off, c.width)
             for c in found]
    return sorted(zip(ranks, found), key=lambda pair: pair[0])


def _apart(a: float, b: float) -> float:
    """The angle (rad) between two palm axes at yaws ``a`` and ``b``, either sign (0 to pi/2)."""
    d = abs(np.angle(np.exp(1j * (a - b))))
    return min(d, np.pi - d)


def _grasp_of(closing: _Closing, radial: np.ndarray, z: float, method: str) -> Grasp:
    """The top-down grasp of a closing, the palm axis pointing away from the base."""
    x_G = np.array([np.cos(closing.yaw), np.sin(closing.yaw), 0.0])
    if np.dot(x_G[:2], radial) < 0:
        x_G = -x_G
    z_G = np.array([0.0, 0.0, -1.0])
    y_G = np.cross(z_G, x_G)
    X_WG = RigidTransform(RotationMatrix(np.column_stack([x_G, y_G, z_G])),
                          [closing.centre[0], closing.centre[1], z])
    return Grasp(X_WG, closing.width, method)
