"""Metric 3D from an RGB-only video: the table plane, the scale, each
object's shape and its 6-DoF motion, so that an RGB-only plan has the same
meaning as an RGB-D plan (points in the table frame W, m).

How it is obtained (and reported in the plan's ``MetricLift``):
- the table's normal from the flat round objects on it (a coaster or a
  plate seen as an ellipse, ``perception.circles``); without one, a camera
  looking down ``MonocularConfig.assumed_pitch_deg`` with no roll, stated
  with a large uncertainty;
- the objects as vertical cylinders standing on the plane
  (``CylinderProxy``): the bottom of each first-frame mask is where it
  meets the table, its width the cylinder's diameter, the top of the mask the
  far side of its top;
- the scale (the camera's height above the table) from the size priors of
  the object names the user gave (``SIZE_PRIORS``) and from the hand's
  metric landmarks where it grasps (PnP: the hand's position in the camera
  frame), combined in log scale weighted by their uncertainties; without
  either, ``MonocularConfig.assumed_camera_height`` is taken, stated as such;
- each moving object's motion by PnP of its tracked keypoints against
  their points on its cylinder.

Everything is first built at unit camera height and then scaled: the scale
changes no angle, only lengths.

Frames: camera C (+z forward, +x right, +y down), table W (z up, the plane
z = 0; ``geometry.table_frame``).
"""

from __future__ import annotations

import dataclasses as dc
from typing import Callable

import cv2
import numpy as np

from orion_drake.geometry import project, table_frame
from orion_drake.perception.hands import skin_mask
from orion_drake.perception.objects import grabcut_in_box
from orion_drake.oog import MetricLift  # noqa: F401  (re-exported: the plan record of the lift)
from orion_drake.perception.circles import table_normal_from_discs


@dc.dataclass(frozen=True)
class SizePrior:
    """Typical size of a kind of object."""

    height: float
    """Height above the table, m."""
    width: float
    """Largest horizontal extent (a mug with its handle), m."""
    relative_sigma: float = 0.25
    """Spread of real instances, as a fraction of the size."""


SIZE_PRIORS: dict[str, SizePrior] = {
    "mug": SizePrior(0.095, 0.115),
    "cup": SizePrior(0.09, 0.08),
    "coaster": SizePrior(0.006, 0.10),
    "plate": SizePrior(0.02, 0.25),
    "bowl": SizePrior(0.07, 0.15),
    "can": SizePrior(0.11, 0.075),
    "pot": SizePrior(0.075, 0.07),
    "succulents": SizePrior(0.10, 0.07, 0.35),
    "succulent": SizePrior(0.10, 0.07, 0.35),
    "vase": SizePrior(0.15, 0.12, 0.4),
}
"""Typical sizes by noun (the last word of an object's name, lower case;
``succulent_pot`` is a ``pot``). Add with ``register_size_prior``."""


def register_size_prior(noun: str, height: float, width: float, relative_sigma: float = 0.25) -> None:
    """Adds (or replaces) the typical size of objects called ``noun``, m."""
    if not (height > 0 and width > 0 and relative_sigma > 0):
        raise ValueError(f"size prior of '{noun}': sizes and spread must be positive")
    SIZE_PRIORS[noun.lower()] = SizePrior(float(height), float(width), float(relative_sigma))


def size_prior(name: str | None) -> SizePrior | None:
    """The size prior of an object name: its last word (``llama vase`` ->
    ``vase``, ``succulent_pot`` -> ``pot``), else the whole name; None if unknown."""
    if not name:
        return None
    words = name.lower().replace("_", " ").split()
    for key in (words[-1] if words else "", " ".join(words)):
        if key in SIZE_PRIORS:
            return SIZE_PRIORS[key]
    return None


@dc.dataclass(frozen=True)
class MonocularConfig:
    """Settings of the RGB-only lift to 3D."""

    assumed_pitch_deg: float = 35.0
    """Without a disc on the table: the camera looks down this far below
    the horizontal (no roll), deg."""
    assumed_pitch_sigma_deg: float = 15.0
    """The uncertainty stated with that assumption, deg."""
    min_normal_sigma_deg: float = 1.5
    """Floor of the disc normal's stated uncertainty, deg."""
    assumed_camera_height: float = 0.5
    """Without a scale cue: the camera's height above the table, m."""
    assumed_height_sigma: float = 0.5
    """The relative uncertainty stated with that assumption."""
    hand_relative_sigma: float = 0.2
    """Relative uncertainty of the scale from the hand's metric landmarks
    (MediaPipe's are an average hand's)."""
    min_height: float = 0.004
    """The lowest object cylinder, m (a coaster)."""
    pnp_min_points: int = 6
    """Visible keypoints needed to solve an object's pose in a frame."""
    pnp_reprojection_px: float = 4.0
    """RANSAC inlier threshold of the pose solve, px."""
    tilt_gain: float = 0.4
    """An object's motion tilts only where turning freely leaves at most
    this fraction of the median reprojection error of turning about the
    table's normal alone."""
    depth_step: float = 0.1
    """How far an object's depth (along the camera's axis, as a fraction of
    the camera's height above the table) may change between frames for the
    cost of every keypoint's being off by ``pnp_reprojection_px``: a small
    object's depth is what its image tells least, so its change is
    regularised."""
    max_step: float = 0.05
    """A pose solve that moves the object's centre further than this from
    the previous frame's, as a fraction of the camera's height above the
    table, is refused (a jump along the ray the image hardly sees)."""
    max_turn_deg: float = 20.0
    """Likewise a solve that turns it further than this from the previous frame, deg."""
    table_step: float = 0.005
    """How far below the table (as a fraction of the camera's height above
    it) the pose solve may put the lowest point of an object's base for the
    cost of every keypoint's being off by ``pnp_reprojection_px``: nothing
    passes through the table, so keypoints a hand drags over a standing
    object do not sink it along the camera's ray or tip it into the table."""
    tilt_clearance: float = 0.005
    """An object whose base is less than this (a fraction of the camera's
    height above the table) above the table turns about the table's normal
    only: it is lifted before it tilts (a pour), so fingers closing on a
    standing box do not tip it."""
    proxy_points: int = 900
    """Points sampled on each object's cylinder (its visible half)."""
    flat_height: float = 0.03
    """An object lower than this (m: a plate, a coaster, a board) is its
    first-frame mask lifted onto the plane of its top, not a cylinder: its
    outline need not be round."""


# ----------------------------------------------------------------------------
# The plane
# ----------------------------------------------------------------------------

def rays(uv: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(N, 3) unnormalised viewing rays (z = 1) of pixels (N, 2), camera frame."""
    uv = np.asarray(uv, float).reshape(-1, 2)
    return np.column_stack([(uv[:, 0] - K[0, 2]) / K[0, 0], (uv[:, 1] - K[1, 2]) / K[1, 1],
                            np.ones(len(uv))])


def assumed_normal(pitch_deg: float) -> np.ndarray:
    """(3,) the table's up normal in C for a camera with no roll looking
    ``pitch_deg`` below the horizontal."""
    a = np.radians(pitch_deg)
    return np.array([0.0, -np.cos(a), -np.sin(a)])


def plane_frame(normal_C: np.ndarray, K: np.ndarray, height: float = 1.0) -> np.ndarray:
    """(4, 4) X_CW of the table with up normal ``normal_C`` (towards the
    camera) ``height`` m below the camera; origin where the ray a little
    below the image centre meets it (as ``perception.objects.estimate_table_plane``)."""
    n = np.asarray(normal_C, float) / np.linalg.norm(normal_C)
    ray = rays(np.array([[K[0, 2], 1.3 * K[1, 2]]]), K)[0]
    s = -height / float(n @ ray) if float(n @ ray) < -1e-6 else None
    point = s * ray if s is not None else -height * n
    return table_frame(n, point).GetAsMatrix4()


def table_normal(masks: list[np.ndarray], names: list[str | None], K: np.ndarray,
                 config: MonocularConfig) -> tuple[np.ndarray, str, float]:
    """(the table's up normal in C, its source, its uncertainty in deg)."""
    discs = table_normal_from_discs(masks, K)
    if discs is not None:
        which = ", ".join(names[i] or f"object {i}" for i in discs.discs)
        return discs.normal_C, f"the ellipse of {which}", max(discs.spread_deg, config.min_normal_sigma_deg)
    return (assumed_normal(config.assumed_pitch_deg),
            f"an assumed camera pitch of {config.assumed_pitch_deg:g} deg (no disc on the table)",
            config.assumed_pitch_sigma_deg)


# ----------------------------------------------------------------------------
# Objects as cylinders
# ----------------------------------------------------------------------------

@dc.dataclass(frozen=True)
class CylinderProxy:
    """An object as a vertical cylinder standing on the table, frame W, m."""

    centre_W: np.ndarray
    """(3,) centre of its footprint, z = 0."""
    radius: float
    height: float

    def scaled(self, s: float) -> CylinderProxy:
        return CylinderProxy(self.centre_W * s, self.radius * s, self.height * s)


def base_ring(proxy: CylinderProxy, count: int = 16) -> np.ndarray:
    """(count, 3) points round the rim of the proxy's base, W (z = 0), m."""
    a = np.linspace(0.0, 2.0 * np.pi, count, endpoint=False)
    ring = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)
    return proxy.centre_W + proxy.radius * ring


def _plane_hits(uv: np.ndarray, K: np.ndarray, X_WC: np.ndarray) -> np.ndarray:
    """(N, 3) where the rays of pixels ``uv`` meet the plane z = 0 of W (NaN
    where they do not, going up)."""
    d_W = rays(uv, K) @ X_WC[:3, :3].T
    c = X_WC[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -c[2] / d_W[:, 2]
    s = np.where(s > 0, s, np.nan)
    return c + s[:, None] * d_W


def fit_cylinder(mask: np.ndarray, K: np.ndarray, X_WC: np.ndarray) -> CylinderProxy:
    """The cylinder whose image fits the (H, W) bool mask: its footprint's
    near edge under the mask's bottom pixels, its diameter their sideways
    extent, its height from the top pixel (the far side of its top)."""
    vv, uu = np.nonzero(mask)
    cols = np.unique(uu)
    bottom = np.array([[u, vv[uu == u].max() + 0.5] for u in cols], float)
    B = _plane_hits(bottom, K, X_WC)
    B = B[np.isfinite(B).all(axis=1)]
    if len(B) < 2:
        raise ValueError("the mask's bottom does not meet the table")
    c_xy = X_WC[:2, 3]
    forward = B[:, :2].mean(axis=0) - c_xy
    forward /= max(np.linalg.norm(forward), 1e-9)
    side = np.array([-forward[1], forward[0]])
    lateral = B[:, :2] @ side
    lo, hi = np.percentile(lateral, 2), np.percentile(lateral, 98)
    radius = max(0.5 * (hi - lo), 1e-4)
    near = np.percentile(B[:, :2] @ forward, 5)
    centre_xy = 0.5 * (lo + hi) * side + (near + radius) * forward
    centre = np.array([*centre_xy, 0.0])
    top = vv.argmin()
    height = _height_at(np.array([uu[top], vv[top] - 0.5], float), centre, radius, forward, K, X_WC)
    return CylinderProxy(centre, radius, max(height, 0.0))


def _height_at(uv_top: np.ndarray, centre: np.ndarray, radius: float, forward: np.ndarray,
               K: np.ndarray, X_WC: np.ndarray) -> float:
    """Height (W z) at which the ray of the top pixel crosses the vertical
    plane through the cylinder's far side, facing the camera."""
    d = rays(uv_top[None], K)[0] @ X_WC[:3, :3].T
    c = X_WC[:3, 3]
    far = centre[:2] + radius * forward
    denom = float(d[:2] @ forward)
    if abs(denom) < 1e-9:
        return 0.0
    s = float((far - c[:2]) @ forward) / denom
    return float(c[2] + s * d[2]) if s > 0 else 0.0


def cylinder_surface(proxy: CylinderProxy, camera_W: np.ndarray, count: int,
                     whole: bool = False) -> np.ndarray:
    """(M, 3) points (W) of the cylinder's half facing the camera and of its
    top where the camera is above it, about ``count`` in all; ``whole``: its
    side all round and its top (a shape proxy: the middle of its footprint is
    its axis, not pulled towards the camera as a seen half's is)."""
    r, h, c = proxy.radius, proxy.height, proxy.centre_W
    side_area, top_area = (2.0 if whole else 1.0) * np.pi * r * h, np.pi * r * r
    step = np.sqrt((side_area + top_area) / max(count, 1))
    view = np.arctan2(camera_W[1] - c[1], camera_W[0] - c[0])
    half = np.pi if whole else 0.5 * np.pi
    n_theta = max(int(2 * half * r / step), 4)
    theta = view + np.linspace(-half, half, n_theta, endpoint=not whole)
    z = np.linspace(0.0, h, max(int(h / step), 2))
    T, Z = np.meshgrid(theta, z)
    side = np.column_stack([c[0] + r * np.cos(T).ravel(), c[1] + r * np.sin(T).ravel(), Z.ravel()])
    if camera_W[2] <= h and not whole:
        return side
    g = np.arange(-r, r + step, step)
    X, Y = np.meshgrid(g, g)
    inside = X**2 + Y**2 <= r * r
    top = np.column_stack([c[0] + X[inside], c[1] + Y[inside], np.full(inside.sum(), h)])
    return np.vstack([side, top])


def flat_surface(mask: np.ndarray, height: float, K: np.ndarray, X_WC: np.ndarray,
                 count: int) -> np.ndarray:
    """(M, 3) W about ``count`` points of a flat object's top: the pixels
    of its (H, W) bool mask where their rays meet the plane ``height`` m
    above the table."""
    vv, uu = np.nonzero(mask)
    step = max(int(np.sqrt(len(uu) / max(count, 1))), 1)
    keep = (uu % step == 0) & (vv % step == 0)
    lowered = np.array(X_WC, float, copy=True)
    lowered[2, 3] -= height
    P = _plane_hits(np.stack([uu[keep], vv[keep]], axis=1).astype(float), K, lowered)
    P = P[np.isfinite(P).all(axis=1)]
    P[:, 2] = height
    return P


def points_on_cylinder(uv: np.ndarray, proxy: CylinderProxy, K: np.ndarray,
                       X_WC: np.ndarray) -> np.ndarray:
    """(N, 3) where the rays of pixels ``uv`` first meet the cylinder (its
    side or its top), W; rays that miss it meet the vertical plane through
    its axis facing the camera."""
    c = X_WC[:3, 3]
    d = rays(uv, K) @ X_WC[:3, :3].T
    o = c - proxy.centre_W
    a = (d[:, :2] ** 2).sum(axis=1)
    b = 2.0 * (d[:, :2] @ o[:2])
    q = o[:2] @ o[:2] - proxy.radius**2
    disc = b * b - 4 * a * q
    with np.errstate(invalid="ignore", divide="ignore"):
        s_side = (-b - np.sqrt(np.maximum(disc, 0.0))) / (2 * a)
        s_top = (proxy.height - c[2]) / d[:, 2]
    p_side = c + s_side[:, None] * d
    p_top = c + s_top[:, None] * d
    side_ok = (disc >= 0) & (s_side > 0) & (p_side[:, 2] >= 0) & (p_side[:, 2] <= proxy.height)
    top_ok = (s_top > 0) & (((p_top[:, :2] - proxy.centre_W[:2]) ** 2).sum(axis=1) <= proxy.radius**2)
    out = np.where(top_ok[:, None] & (~side_ok[:, None] | (s_top < s_side)[:, None]), p_top, p_side)
    missed = ~(side_ok | top_ok)
    if missed.any():
        facing = c[:2] - proxy.centre_W[:2]
        facing /= max(np.linalg.norm(facing), 1e-9)
        with np.errstate(invalid="ignore", divide="ignore"):
            s = (proxy.centre_W[:2] - c[:2]) @ facing / (d[missed, :2] @ facing)
        out[missed] = c + s[:, None] * d[missed]
    return out


# ----------------------------------------------------------------------------
# The scale
# ----------------------------------------------------------------------------

def combine_log_scales(cues: list[tuple[float, float]]) -> tuple[float, float]:
    """(scale, relative uncertainty) from cues (scale, relative sigma),
    weighted by inverse variance in log scale; the uncertainty is the larger
    of the combined sigma and the cues' weighted spread."""
    logs = np.log([s for s, _ in cues])
    w = 1.0 / np.square([max(sig, 1e-3) for _, sig in cues])
    mean = float(np.sum(w * logs) / np.sum(w))
    sigma = float(np.sqrt(1.0 / np.sum(w)))
    if len(cues) > 1:
        spread = float(np.sqrt(np.sum(w * (logs - mean) ** 2) / np.sum(w)))
        sigma = max(sigma, spread)
    return float(np.exp(mean)), sigma


def prior_scale_cues(proxies: list[CylinderProxy], names: list[str | None]
                     ) -> list[tuple[str, float, float]]:
    """(name, scale, relative sigma) per object with a size prior: the
    factor from the unit-height reconstruction to metres, from its width and
    (for objects taller than wide enough to measure) its height."""
    out = []
    for proxy, name in zip(proxies, names):
        prior = size_prior(name)
        if prior is None:
            continue
        out.append((f"{name} width", prior.width / (2 * proxy.radius), prior.relative_sigma))
        if prior.height >= TALL_PRIOR and proxy.height > 0:
            out.append((f"{name} height", prior.height / proxy.height, prior.relative_sigma))
    return out


TALL_PRIOR = 0.03
"""Objects at least this tall (their prior, m) also give the scale from
their height; a flat one's measured height is too uncertain."""


def hand_scale_cue(contact_C: np.ndarray, uv: np.ndarray, proxy: CylinderProxy, K: np.ndarray,
                   X_WC_unit: np.ndarray) -> float | None:
    """The scale from the hand: its contact point ``contact_C`` (metric, C,
    from the landmarks' PnP) against the grasped object's surface point under
    the same pixel at unit scale (depth ratio); None behind the camera."""
    p_W = points_on_cylinder(np.asarray(uv, float)[None], proxy, K, X_WC_unit)[0]
    p_C = np.linalg.inv(X_WC_unit)[:3] @ np.append(p_W, 1.0)
    if not (np.isfinite(p_C).all() and p_C[2] > 1e-6 and contact_C[2] > 0):
        return None
    return float(contact_C[2] / p_C[2])


# ----------------------------------------------------------------------------
# Motion
# ----------------------------------------------------------------------------

def solve_motion(model_C0: np.ndarray, uv: np.ndarray, visible: np.ndarray, K: np.ndarray,
                 up_C: np.ndarray, config: MonocularConfig,
                 base: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """(T, 4, 4) an object's rigid motion X_C0C in the camera frame from
    frame 0 (p_C(t) = X p_C(0)), fitted frame by frame to its tracked
    keypoints (model (N, 3) in C at frame 0; uv (T, N, 2) px; visible
    (T, N)) from the previous frame's pose, with a robust loss. A small
    object's image tells its tilt poorly: the motion turns about the
    table's normal (``up_C``) only, unless turning freely fits the image
    markedly better (``MonocularConfig.tilt_gain``: a box tilted to pour).
    Held where too few keypoints are seen or the fit jumps
    (``max_step``, ``max_turn_deg``). ``base``: ((M, 3) points of the
    object's base at frame 0, C; (3,) a point of the table plane, C): a pose
    that puts the base under the table costs (``table_step``), and an object
    standing on the table does not tilt (``tilt_clearance``)."""
    T = uv.shape[0]
    out = np.tile(np.eye(4), (T, 1, 1))
    model = np.asarray(model_C0, float)
    centre = model.mean(axis=0)
    last = 0
    for t in range(1, T):
        out[t] = out[t - 1]
        sel = visible[t]
        if sel.sum() < config.pnp_min_points:
            continue
        X = _fit_pose(model[sel], uv[t, sel], K, centre, up_C, out[t - 1], config, base)
        prev = out[last]
        step = np.linalg.norm(X[:3, :3] @ centre + X[:3, 3] - prev[:3, :3] @ centre - prev[:3, 3])
        turn = np.degrees(np.arccos(np.clip((np.trace(X[:3, :3] @ prev[:3, :3].T) - 1) / 2, -1, 1)))
        gap = t - last
        if step > config.max_step * gap or turn > config.max_turn_deg * gap:
            continue
        out[t], last = X, t
    return out


def _pose(x: np.ndarray, centre: np.ndarray, up_C: np.ndarray, X0: np.ndarray) -> np.ndarray:
    """X_C0C of parameters ``x``: (yaw, t) or (rotation vector, t), a turn
    about the object's moved centre (and, for yaw, about ``up_C``) after ``X0``."""
    R = _rotation(up_C * x[0]) if len(x) == 4 else _rotation(x[:3])
    t = x[-3:]
    c = X0[:3, :3] @ centre + X0[:3, 3]
    X = np.eye(4)
    X[:3, :3] = R @ X0[:3, :3]
    X[:3, 3] = R @ (X0[:3, 3] - c) + c + t
    return X


def _rotation(rotvec: np.ndarray) -> np.ndarray:
    return cv2.Rodrigues(np.asarray(rotvec, float).reshape(3, 1))[0]


def _fit_pose(model: np.ndarray, uv: np.ndarray, K: np.ndarray, centre: np.ndarray,
              up_C: np.ndarray, X0: np.ndarray, config: MonocularConfig,
              base: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """The pose X_C0C fitting the keypoints best from ``X0``: turning about
    the normal only, or freely where that fits markedly better; with
    ``base`` (``solve_motion``'s), kept out of the table."""
    from scipy.optimize import least_squares

    z0 = float((X0[:3, :3] @ centre + X0[:3, 3])[2])
    each = np.sqrt(len(model)) * config.pnp_reprojection_px
    weight = each / config.depth_step

    def residuals(x):
        X = _pose(x, centre, up_C, X0)
        depth_change = float((X[:3, :3] @ centre + X[:3, 3])[2]) - z0
        r = np.append((project(model @ X[:3, :3].T + X[:3, 3], K) - uv).ravel(),
                      weight * depth_change)
        if base is None:
            return r
        return np.append(r, each / config.table_step * max(-_base_height(X, base, up_C), 0.0))

    def fit(n: int) -> tuple[float, np.ndarray]:
        """(the median residual, the pose) with ``n`` parameters: 4 yaw, 6 free."""
        r = least_squares(residuals, np.zeros(n), loss="soft_l1", f_scale=config.pnp_reprojection_px)
        return float(np.median(np.abs(r.fun))), _pose(r.x, centre, up_C, X0)

    yaw_err, yaw_X = fit(4)
    if base is not None and _base_height(X0, base, up_C) < config.tilt_clearance:
        return yaw_X  # Standing on the table: it does not tilt.
    free_err, free_X = fit(6)
    return free_X if free_err < config.tilt_gain * yaw_err else yaw_X


def _base_height(X_C0C: np.ndarray, base: tuple[np.ndarray, np.ndarray], up_C: np.ndarray) -> float:
    """How far above the table (unit scale, along ``up_C``) the lowest
    point of an object's base (``solve_motion``'s ``base``) is at pose ``X_C0C``."""
    points_C, table_C = base
    return float(np.min((points_C @ X_C0C[:3, :3].T + X_C0C[:3, 3] - table_C) @ up_C))


def scale_motion(X_C0C: np.ndarray, s: float) -> np.ndarray:
    """Motions solved at unit scale, their translations scaled by ``s``."""
    out = np.array(X_C0C, float, copy=True)
    out[..., :3, 3] *= s
    return out


def pixels_in_mask(points_C: np.ndarray, mask: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(M, 2) int pixels (v, u) of points (M, 3, camera frame): where each
    projects, or, outside the (H, W) bool ``mask``, the mask's nearest pixel
    (whose colour the point takes)."""
    from scipy.ndimage import distance_transform_edt

    H, W = mask.shape
    uv = project(points_C, K)
    u = np.clip(np.round(uv[:, 0]).astype(int), 0, W - 1)
    v = np.clip(np.round(uv[:, 1]).astype(int), 0, H - 1)
    if not mask.any():
        return np.stack([v, u], axis=1)
    _, (iv, iu) = distance_transform_edt(~mask, return_indices=True)
    return np.stack([iv[v, u], iu[v, u]], axis=1)


def settle_on_support(X_C0C: np.ndarray, cloud0_C: np.ndarray, supports_C: list[np.ndarray],
                      X_WC: np.ndarray, weight: np.ndarray, footprint: float = 0.01,
                      refit: Callable[[float], np.ndarray | None] | None = None,
                      centre0_C: np.ndarray | None = None) -> np.ndarray:
    """(T, 4, 4) an object's motion (camera frame, from frame 0) corrected
    so that where the video leaves it, it stands on what is under it: the
    table (z = 0 of W) or the top of a cloud of ``supports_C`` (C, at the
    video's end) under its footprint (within ``footprint`` m). Depth along
    the camera's ray is what a monocular pose solve knows least, so the end
    pose slides along the ray through the object's centre, which keeps its
    image. Better, where ``refit`` (support height m -> the footprint
    centre (3,) W seen in the last frame, its z the height the object's
    bottom is at, or None) finds the object again in the video's last frame
    on one of the supports (``refit_on_supports``), its footprint centre
    (``centre0_C``: at frame 0, C) is moved there. The correction is ramped
    in over its motion: ``weight`` (T,) of it at each frame (0 before the
    motion, 1 from where it rests)."""
    X_CW = np.linalg.inv(X_WC)
    end_C = cloud0_C @ X_C0C[-1, :3, :3].T + X_C0C[-1, :3, 3]
    end_W = end_C @ X_WC[:3, :3].T + X_WC[:3, 3]
    supports_W = [P @ X_WC[:3, :3].T + X_WC[:3, 3] for P in supports_C]
    support = _support_height(end_W, supports_W, footprint)
    bottom = float(np.percentile(end_W[:, 2], 2))
    seen = refit_on_supports(refit, supports_W) if refit is not None else None
    if seen is not None and centre0_C is not None:
        centre_W = X_WC[:3, :3] @ (X_C0C[-1, :3, :3] @ centre0_C + X_C0C[-1, :3, 3]) + X_WC[:3, 3]
        shift_W = np.array([*(seen[:2] - centre_W[:2]), seen[2] - bottom])
    else:
        ray_W = X_WC[:3, :3] @ end_C.mean(axis=0)
        ray_W /= np.linalg.norm(ray_W)
        if abs(ray_W[2]) < 1e-3:
            return X_C0C
        shift_W = ray_W * (support - bottom) / ray_W[2]
    shift_C = X_CW[:3, :3] @ shift_W
    out = np.array(X_C0C, float, copy=True)
    out[:, :3, 3] += weight[:, None] * shift_C
    return out


def refit_on_supports(refit: Callable[[float], np.ndarray | None], supports_W: list[np.ndarray],
                      margin: float = 0.01) -> np.ndarray | None:
    """Where ``refit`` (as ``settle_on_support``'s) finds the object on the
    highest of the supports (W clouds) that the footprint it finds at that
    support's top (95th height percentile) lies over (within the support's
    footprint radius plus ``margin`` of its centre, m); else on the table.
    One view cannot tell an object set on (or into) another from one standing
    behind it: a step ends with the object where it was put, on or in what
    it overlaps."""
    for P in sorted((P for P in supports_W if len(P) >= 10), key=lambda P: -np.percentile(P[:, 2], 95)):
        seen = refit(float(np.percentile(P[:, 2], 95)))
        if seen is None:
            continue
        lo, hi = np.percentile(P[:, :2], 2, axis=0), np.percentile(P[:, :2], 98, axis=0)
        if np.linalg.norm(seen[:2] - 0.5 * (lo + hi)) < 0.5 * float(np.max(hi - lo)) + margin:
            return seen
    return refit(0.0)


def _support_height(end_W: np.ndarray, supports_W: list[np.ndarray], footprint: float) -> float:
    """The height (W z, m) of what is under a cloud's footprint: the highest
    top of the support clouds whose points lie under it, else the table (0)."""
    from scipy.spatial import cKDTree

    tree = cKDTree(end_W[:, :2])
    best = 0.0
    for P in supports_W:
        if len(P) == 0:
            continue
        under = np.isfinite(tree.query(P[:, :2], distance_upper_bound=footprint)[0])
        if under.sum() >= 5:
            best = max(best, float(np.percentile(P[under, 2], 95)))
    return best


def box_around(uv: np.ndarray, shape: tuple[int, int], pad: float = 0.15) -> tuple[int, int, int, int] | None:
    """(x0, y0, x1, y1) px: the box of pixels ``uv`` (N, 2), padded by
    ``pad`` of its size and clipped to an image of ``shape`` (H, W); None
    when less than 8 px wide or tall."""
    H, W = shape
    (u0, v0), (u1, v1) = np.min(uv, axis=0), np.max(uv, axis=0)
    du, dv = pad * (u1 - u0), pad * (v1 - v0)
    x0, y0 = int(max(u0 - du, 0)), int(max(v0 - dv, 0))
    x1, y1 = int(min(u1 + du, W - 1)), int(min(v1 + dv, H - 1))
    return None if x1 - x0 < 8 or y1 - y0 < 8 else (x0, y0, x1, y1)


def refit_footprint(rgb: np.ndarray, box: tuple[int, int, int, int] | None, K: np.ndarray,
                    X_WC: np.ndarray, support: float, height: float,
                    sink_tolerance: float = 0.015, seed: int = 0) -> np.ndarray | None:
    """(3,) W the footprint centre of the object in ``box`` (x0, y0, x1, y1
    px) of the frame ``rgb``, and (z) the height its bottom is at: cut out
    by GrabCut in the box, fitted as a cylinder standing at height
    ``support`` (m). An object ``height`` m tall whose cut stands more than
    ``sink_tolerance`` m less above the support is set into it (a pot in a
    vase: the reference's front hides its lower part): its bottom is that
    much lower, not below the table. None where no cut is found."""
    if box is None:
        return None
    x0, y0, x1, y1 = box
    cut = grabcut_in_box(rgb, box, seed)
    if cut.sum() < 0.1 * (x1 - x0) * (y1 - y0):
        return None
    lowered = np.array(X_WC, float, copy=True)
    lowered[2, 3] -= support
    try:
        proxy = fit_cylinder(cut, K, lowered)
    except ValueError:
        return None
    sink = height - proxy.height
    bottom = max(support - sink, 0.0) if sink > sink_tolerance else support
    return np.array([proxy.centre_W[0], proxy.centre_W[1], bottom])


def colour_likelihood(rgb: np.ndarray, mask0: np.ndarray, rgb0: np.ndarray, bins: int = 16) -> np.ndarray:
    """(H, W) float: how much more likely each pixel's colour (hue and
    saturation, 2D histogram of ``bins`` per axis; value ignored: light and
    shade change it) is among the object's first-frame pixels (``mask0`` in
    ``rgb0``) than in the first frame as a whole."""
    ratio = (_hs_hist(rgb0, mask0, bins) + 1e-6) / (_hs_hist(rgb0, None, bins) + 1e-4)
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    h = (hsv[..., 0].astype(int) * bins) // 180
    s = (hsv[..., 1].astype(int) * bins) // 256
    return ratio[h, s]


def _hs_hist(rgb: np.ndarray, mask: np.ndarray | None, bins: int = 16) -> np.ndarray:
    """(bins, bins) the normalised hue-saturation histogram of an RGB image's
    pixels in ``mask`` (None: all)."""
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    h = cv2.calcHist([hsv], [0, 1], None if mask is None else mask.astype(np.uint8),
                     [bins, bins], [0, 180, 0, 256])
    return h / max(float(h.sum()), 1.0)


def _changed_regions(rgb0: np.ndarray, rgb: np.ndarray, changed: np.ndarray, mask0: np.ndarray,
                     min_ratio: float) -> list[np.ndarray]:
    """The regions (H, W) bool where the image changed since ``rgb0``
    (``changed``) in pixels of the colour of the object of ``mask0``
    (``colour_likelihood`` at least ``min_ratio``; skin and near it excluded
    unless the object is skin-coloured)."""
    likely = colour_likelihood(rgb, mask0, rgb0) >= min_ratio
    if skin_mask(rgb0)[mask0].mean() < 0.3:
        likely &= ~cv2.dilate(skin_mask(rgb).astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool)
    region = (changed & likely).astype(np.uint8)
    region = cv2.morphologyEx(region, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    region = cv2.morphologyEx(region, cv2.MORPH_CLOSE, np.ones((7, 7), np.uint8))
    n, labels = cv2.connectedComponents(region)
    return [labels == i for i in range(1, n)]


def relocate_by_change(rgb0: np.ndarray, rgb: np.ndarray, masks0: list[np.ndarray],
                       expected_uv: list[np.ndarray], diff_threshold: float = 30.0,
                       min_ratio: float = 2.0, area_range: tuple[float, float] = (0.15, 3.0),
                       max_cost: float = 1.2) -> list[np.ndarray | None]:
    """Per moved object (first-frame masks ``masks0``), (H, W) bool where it
    is in the frame ``rgb`` of a still camera, or None. An object's new place
    is where the image changed since the first frame ``rgb0`` (it was not
    there) in pixels of its colour (``_changed_regions``); each object is
    given its own region by a minimum-cost assignment, the cost: the regions'
    colour (hue-saturation histograms, Bhattacharyya distance), their area
    against its first-frame area (log ratio; outside ``area_range``:
    impossible) and their distance from ``expected_uv`` (px, where its
    tracked keypoints put it; 1 per 800 px: a tie-break, the keypoints of an
    object carried hidden in the hand may have drifted far). Assignments
    above ``max_cost`` are refused."""
    from scipy.optimize import linear_sum_assignment

    a = cv2.GaussianBlur(rgb0, (5, 5), 0).astype(int)
    b = cv2.GaussianBlur(rgb, (5, 5), 0).astype(int)
    changed = np.abs(a - b).max(axis=2) > diff_threshold
    regions = []
    for mask0 in masks0:
        regions += _changed_regions(rgb0, rgb, changed, mask0, min_ratio)
    if not regions or not masks0:
        return [None] * len(masks0)
    cost = np.full((len(masks0), len(regions)), 1e3)
    for i, (mask0, uv) in enumerate(zip(masks0, expected_uv)):
        h0, area0 = _hs_hist(rgb0, mask0), float(mask0.sum())
        for j, r in enumerate(regions):
            area = float(r.sum())
            if not area_range[0] * area0 <= area <= area_range[1] * area0:
                continue
            vv, uu = np.nonzero(r)
            colour = cv2.compareHist(h0, _hs_hist(rgb, r), cv2.HISTCMP_BHATTACHARYYA)
            distance = np.linalg.norm([uu.mean() - uv[0], vv.mean() - uv[1]]) / 800.0
            cost[i, j] = colour + 0.5 * abs(np.log(area / area0)) + distance
    rows, cols = linear_sum_assignment(cost)
    out: list[np.ndarray | None] = [None] * len(masks0)
    for i, j in zip(rows, cols):
        if cost[i, j] <= max_cost:
            out[i] = regions[j]
    return out
