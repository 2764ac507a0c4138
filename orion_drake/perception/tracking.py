"""Keypoint tracking through a video, TAP style: a position and a visibility
per keypoint and frame.

Default tracker: OpenCV pyramidal Lucas-Kanade with a forward-backward check
and an appearance check (a point whose colour no longer matches its first-frame
colour is occluded, e.g. by the hand). Occluded points follow their object:
with depth, by the object's rigid motion fitted (Kabsch, outliers rejected) to
its visible keypoints in 3D; without depth, by a 2D similarity fitted to them.
Invalid depth under a visible keypoint is filled from the same rigid motion.

With depth, objects behave as objects do: a still object stays still unless
most of its seen keypoints agree on one motion, or a hand that has held it for
a while lifts it (then, while hidden in the hand, it follows the hand's rigid
motion, corrected by ICP of its surface against the depth image); an object
just set down is not moved again by the hand letting go of it.

``DenseFlowTracker`` (the "Dense-Correspondence" baseline) advects the points
with Farneback dense optical flow instead, with the same checks.
"""

from __future__ import annotations

import dataclasses as dc

import cv2
import numpy as np
from tqdm import tqdm

from orion_drake.geometry import (
    backproject,
    icp_point_to_point,
    kabsch,
    project,
    rotation_angle,
)


@dc.dataclass
class KeypointTracks:
    uv: np.ndarray
    """(T, N, 2) pixel positions (u right, v down)."""
    visible: np.ndarray
    """(T, N) whether each keypoint is seen."""
    object_index: np.ndarray
    """(N,) which object each keypoint belongs to."""
    p_C: np.ndarray | None
    """(T, N, 3) camera-frame positions (m), with depth; None RGB-only."""
    X_C0C: np.ndarray | None
    """(n_objects, T, 4, 4) each object's rigid motion in the camera frame from
    frame 0 to frame t (p_C(t) = X p_C(0)); None RGB-only."""


def sample_keypoints(mask: np.ndarray, rgb: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` pixels (u, v) inside ``mask``: corners first (they track best),
    then random pixels of the mask."""
    eroded = cv2.erode(mask.astype(np.uint8), np.ones((5, 5), np.uint8))
    if eroded.sum() < n:
        eroded = mask.astype(np.uint8)
    gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    corners = cv2.goodFeaturesToTrack(gray, maxCorners=n, qualityLevel=0.005, minDistance=4,
                                      mask=eroded)
    points = [] if corners is None else [c.ravel() for c in corners]
    v, u = np.nonzero(eroded)
    if len(u) == 0:
        return np.zeros((0, 2), np.float32)
    need = n - len(points)
    if need > 0:
        pick = rng.choice(len(u), size=need, replace=len(u) < need)
        points += [np.array([u[i], v[i]], float) for i in pick]
    return np.asarray(points[:n], np.float32)


def _depth_at(depth: np.ndarray, uv: np.ndarray, radius: int = 2) -> np.ndarray:
    """Depth (m) at pixels: the reading there, or the median of valid readings
    within ``radius`` px, or 0 when there is none."""
    H, W = depth.shape
    u = np.clip(np.round(uv[:, 0]).astype(int), 0, W - 1)
    v = np.clip(np.round(uv[:, 1]).astype(int), 0, H - 1)
    z = depth[v, u].astype(float)
    for i in np.nonzero(z <= 0)[0]:
        patch = depth[max(0, v[i] - radius):v[i] + radius + 1, max(0, u[i] - radius):u[i] + radius + 1]
        good = patch[patch > 0]
        z[i] = float(np.median(good)) if len(good) else 0.0
    return z


def _depth_near(depth: np.ndarray, uv: np.ndarray, z_expected: np.ndarray, radius: int = 2) -> np.ndarray:
    """Per pixel, the valid reading within ``radius`` px closest to the
    expected depth (0 when there is none)."""
    H, W = depth.shape
    u = np.clip(np.round(uv[:, 0]).astype(int), 0, W - 1)
    v = np.clip(np.round(uv[:, 1]).astype(int), 0, H - 1)
    offsets = np.arange(-radius, radius + 1)
    du, dv = np.meshgrid(offsets, offsets)
    uu = np.clip(u[:, None] + du.ravel()[None], 0, W - 1)
    vv = np.clip(v[:, None] + dv.ravel()[None], 0, H - 1)
    patch = depth[vv, uu].astype(float)
    cost = np.where(patch > 0, np.abs(patch - z_expected[:, None]), np.inf)
    best = np.argmin(cost, axis=1)
    z = patch[np.arange(len(u)), best]
    return np.where(np.isfinite(cost[np.arange(len(u)), best]), z, 0.0)


def _robust_rigid(P: np.ndarray, Q: np.ndarray, threshold: float = 0.012):
    """Kabsch with two rounds of outlier rejection; (X 4x4, inlier mask)."""
    inliers = np.ones(len(P), bool)
    X = None
    for _ in range(3):
        if inliers.sum() < 3:
            return None, inliers
        X = kabsch(P[inliers], Q[inliers])
        err = np.linalg.norm((X @ P.T).T - Q, axis=1)
        new = err < max(threshold, 2.5 * np.median(err[inliers]))
        if np.array_equal(new, inliers):
            break
        inliers = new
    return X.GetAsMatrix4(), inliers


class _TrackerBase:
    def __init__(self, fb_threshold: float = 1.5, colour_threshold: float = 70.0,
                 motion_gate: float = 0.02, occlusion_margin: float = 0.015):
        self.fb_threshold = fb_threshold
        """Largest forward-backward error of a seen point, px."""
        self.colour_threshold = colour_threshold
        """Largest RGB distance to the first-frame colour, for dark pixels."""
        self.motion_gate = motion_gate
        """Largest distance (m) of a seen point from its predicted position."""
        self.occlusion_margin = occlusion_margin
        """A depth reading this much (m) nearer than the point means an occluder."""
        self.rest_tolerance = 0.006
        """Distance (m) within which a point supports "the object has not moved"."""
        self.max_step = 0.03
        """Largest motion (m per frame) of any keypoint of an accepted fit."""
        self.min_step = 0.001
        """Smallest mean keypoint motion (m per frame) taken as motion, not drift."""
        self.min_texture = 1e-4
        """Smallest structure-tensor eigenvalue (image in [0, 1]) of a trackable point."""
        self.hand_reach = 0.04
        """Distance (m) of the hand within which a still object may start to move."""
        self.grip_contact = 0.015
        """Distance (m) of the hand to an object it holds."""
        self.grasp_frames = 8
        """Frames the hand must touch a still object before it can lift it."""
        self.settle_frames = 6
        """Frames without motion after which an object counts as at rest."""
        self.carried_distance = 0.02
        """Travel (m) between two rests that counts as carried and set down."""
        self.carry_vote_margin = 0.15
        """Without depth: an object with too few keypoints seen to follow
        them moves with what moves over it (a hand) only when that brings
        this much larger a share of its keypoints onto their first-frame
        colour than staying does (< 0: never)."""
        self.carry_min_share = 0.2
        """... and at least this share."""
        self.carry_table_share = 0.3
        """... and only once this share of its hidden keypoints shows, where
        it stood, the colours round it (the table: the object has left its
        place; a hand over it, or an object set on it, shows other colours)."""
        self.carry_release_margin = 0.05
        """A carried object is let go where staying keeps this much larger a
        share of its keypoints on their colour than moving on does."""
        self.carry_keep_share = 0.1
        """A carried object is let go where under this share of its hidden
        keypoints show their first-frame colour."""
        self.carry_mover_like = 0.25
        """A keypoint whose first-frame colour is that of this share of the
        moving features (a cork coaster's, a hand's) does not vote."""
        self.carry_margin = 12
        """Pixels round an object's keypoints where what moves over it is looked for."""
        self.carry_min_features = 6
        """Fewest moving corner features that make a motion over an object."""
        self.carry_min_motion = 1.0
        """Image motion (px per frame) of a corner feature that counts as moving."""

    def _flow(self, prev_gray, gray, uv):  # -> (uv_new, ok)
        raise NotImplementedError

    def _rigid_step(self, X_prev, X_prev2, p0, uv_obs, seen, depth, K, may_move=True):
        """One object's motion at one frame, with depth.

        The object's pose is predicted at constant velocity; a tracked point
        counts as seen only when its 3D position agrees with the prediction (it
        was not dragged off by the hand) and nothing stands in front of the
        predicted point (the depth there is not nearer than the point). The
        pose is fitted to the seen points; all keypoints take their positions
        from it. Returns (X, seen, p_C, uv)."""
        X_pred = X_prev @ np.linalg.inv(X_prev2) @ X_prev
        pred = (X_pred[:3, :3] @ p0.T).T + X_pred[:3, 3]
        # At an object's silhouette the reading under a point may be the
        # background: take the nearby reading that agrees best with the point.
        z = _depth_near(depth, uv_obs, pred[:, 2])
        q = backproject(uv_obs[:, 0], uv_obs[:, 1], z, K)
        z_front = _depth_at(depth, project(pred, K))
        occluded = (z_front > 0) & (z_front < pred[:, 2] - self.occlusion_margin)
        candidates = seen & (z > 0) & ~occluded & (
            np.linalg.norm(q - pred, axis=1) < self.motion_gate)
        # Two hypotheses: the object stays (as objects do unless moved) or it
        # moves rigidly. Motion must be backed clearly better than rest, so
        # points dragged along by a hand or another object cannot move it.
        at_rest = (X_prev[:3, :3] @ p0.T).T + X_prev[:3, 3]
        usable = seen & (z > 0) & ~occluded
        static = usable & (np.linalg.norm(q - at_rest, axis=1) < self.rest_tolerance)
        X_new, seen_now = X_prev, static
        good = np.nonzero(candidates)[0]
        if len(good) >= 4 and may_move:
            X_fit, inliers = _robust_rigid(p0[good], q[good])
            n_moving = int(inliers.sum()) if X_fit is not None else 0
            steps = np.linalg.norm((X_fit[:3, :3] @ p0.T).T + X_fit[:3, 3] - at_rest, axis=1) \
                if X_fit is not None else np.zeros(1)
            shift = float(steps.mean())
            if steps.max() > self.max_step:  # A degenerate fit (e.g. points in a line).
                n_moving = 0
            moving = not np.array_equal(X_prev, X_prev2)
            if not moving and n_moving < 0.5 * len(p0):
                # A still object starts to move on its own points only when
                # most of them agree: fingers closing or opening round it, an
                # arm or its shadow passing, drag a few points along. An object
                # hidden in a hand starts when the hand lifts it (track()).
                n_moving = 0
            # A moving object keeps moving while its points follow one motion;
            # a still one needs motion backed clearly better than rest.
            backed = moving or n_moving > max(1.3 * static.sum(), static.sum() + 3)
            if n_moving >= max(4, 0.1 * len(p0)) and shift > self.min_step and backed:
                X_new = X_fit
                seen_now = np.zeros(len(p0), bool)
                seen_now[good[inliers]] = True
        # Positions from the rigid fit (less noisy than single readings).
        fitted = (X_new[:3, :3] @ p0.T).T + X_new[:3, 3]
        uv = np.where(seen_now[:, None], uv_obs, project(fitted, K)).astype(np.float32)
        return X_new, seen_now, fitted, uv

    def track(self, demo, uv0: np.ndarray, object_index: np.ndarray, K: np.ndarray,
              progress: bool = False, frames=None, hand_points=None,
              up_C: np.ndarray | None = None,
              object_clouds: list[np.ndarray] | None = None) -> KeypointTracks:
        """Tracks keypoints ``uv0`` (N, 2) of frame 0 through ``demo``.

        ``hand_points(rgb, depth) -> (M, 3)``: the hand's points in the camera
        frame. With it, an object at rest only starts to move while the hand
        is within ``hand_reach`` of it (objects do not move by themselves: this
        keeps points dragged by an arm or its shadow from moving a still
        object). With ``up_C`` too (the table's normal in the camera frame), an
        object hidden in the hand (fewer than 4 of its points seen) moves with
        the hand: it starts to when the hand touching it lifts, and follows the
        hand's translation while it moves. ``object_clouds``: each object's
        first-frame surface (camera frame, m), to correct by ICP a pose
        carried by the hand."""
        T = demo.num_frames
        N = len(uv0)
        n_obj = int(object_index.max()) + 1 if N else 0
        use_depth = demo.has_depth
        s = _TrackState.empty(T, N, n_obj, use_depth)
        iterator = frames if frames is not None else demo.frames()
        iterator = tqdm(iterator, total=T, desc="tracking", unit="frame", disable=not progress,
                        leave=False)
        prev_gray = None
        for t, rgb, depth in iterator:
            gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
            blurred = cv2.blur(rgb, (3, 3)).astype(np.float32)
            if t == 0:
                self._start(s, uv0, gray, blurred, depth, K)
                if not use_depth:
                    s.around = self._surroundings(blurred, uv0, object_index)
                    s.distinct = np.ones(N, bool)
                    for k, palette in enumerate(s.around):
                        sel = object_index == k
                        s.distinct[sel] = ~self._like(s.ref_colour[sel], palette)
                prev_gray = gray
                continue
            new, seen = self._image_step(s, t, prev_gray, gray, blurred)
            if use_depth:
                hand = hand_points(rgb, depth) if hand_points is not None else None
                self._move_objects(s, t, new, seen, object_index, depth, K, hand, up_C, object_clouds)
                s.hand_prev = hand
            else:
                left = _follow_similarity(s, t, new, seen, object_index)
                if self.carry_vote_margin >= 0:
                    self._follow_movers(s, t, prev_gray, gray, blurred, new, seen, object_index, left)
            s.uv[t] = new
            s.vis[t] = seen
            prev_gray = gray
        return KeypointTracks(s.uv, s.vis, object_index.copy(), s.p_C, s.X)

    def _start(self, s: _TrackState, uv0: np.ndarray, gray: np.ndarray, blurred: np.ndarray,
               depth: np.ndarray | None, K: np.ndarray) -> None:
        """Frame 0: every keypoint seen (with depth, where depth reads), its
        colour the reference; with depth, the keypoints lifted to 3D."""
        s.uv[0] = uv0
        s.vis[0] = True
        s.ref_colour = _sample(blurred, uv0)
        # Points on textureless patches cannot be tracked by image
        # motion (they slide); they follow their object's fit only.
        eig = cv2.cornerMinEigenVal(gray.astype(np.float32) / 255.0, 7, 3)
        s.trackable = _sample(eig[..., None], uv0)[:, 0] > self.min_texture
        if s.p_C is not None:
            z = _depth_at(depth, uv0, radius=4)
            s.p0 = backproject(uv0[:, 0], uv0[:, 1], z, K)
            s.p_C[0] = s.p0
            s.rest_points = s.p0.copy()
            s.vis[0] &= z > 0

    def _image_step(self, s: _TrackState, t: int, prev_gray: np.ndarray, gray: np.ndarray,
                    blurred: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The keypoints' image motion from frame t-1 to t: (N, 2) new pixels
        and (N,) whether each is seen (flow checked, inside the image, its
        first-frame colour, on texture)."""
        H, W = gray.shape
        new, ok = self._flow(prev_gray, gray, s.uv[t - 1])
        inside = (new[:, 0] >= 0) & (new[:, 0] <= W - 1) & (new[:, 1] >= 0) & (new[:, 1] <= H - 1)
        colour_ok = np.zeros(len(new), bool)
        colour_ok[inside] = _same_surface(_sample(blurred, new[inside]), s.ref_colour[inside],
                                          self.colour_threshold)
        return new, ok & inside & colour_ok & s.trackable

    def _follow_movers(self, s: _TrackState, t: int, prev_gray: np.ndarray, gray: np.ndarray,
                       blurred: np.ndarray, new: np.ndarray, seen: np.ndarray,
                       object_index: np.ndarray, objects: list[int]) -> None:
        """Without depth, for each of ``objects`` (too few keypoints seen to
        follow them: hidden in a hand, or evenly coloured): two hypotheses
        of where its keypoints are, that it stays and that it moves with what
        moves over it (``_motion_over``), the one that keeps clearly more of
        its keypoints on their first-frame colour (``carry_vote_margin``)
        wins: a hand carrying a can takes the can's colours along, a hand
        passing over a board leaves the board's where they were. Keypoints
        of the mover's own colours, or of the colours round the object (a
        cork coaster's on a wooden table), do not vote. An object at rest
        keeps the moving hypothesis apart (``_TrackState.carry_uv``), started
        afresh wherever the motion stops or the hypothesis loses, until it
        wins where the table shows through the object's place
        (``carry_table_share``); a carried one is let go where staying wins
        (``carry_release_margin``) or its colours are lost
        (``carry_keep_share``) (``new`` updated in place)."""
        for k in range(len(s.released)):
            if k not in objects:
                s.carried[k], s.carry_uv[k] = False, None
                continue
            idx = np.nonzero(object_index == k)[0]
            hidden = idx[~seen[idx]]
            if len(hidden):
                self._follow_mover(s, k, prev_gray, gray, blurred, new, idx, hidden)

    def _follow_mover(self, s: _TrackState, k: int, prev_gray: np.ndarray, gray: np.ndarray,
                      blurred: np.ndarray, new: np.ndarray, idx: np.ndarray,
                      hidden: np.ndarray) -> None:
        """``_follow_movers`` for object ``k`` (its keypoints ``idx``, the
        hidden ones ``hidden``, indices into ``new``)."""
        step = (self._carry_on if s.carried[k] else self._pick_up)
        step(s, k, prev_gray, gray, blurred, new, np.isin(idx, hidden), idx, hidden)

    def _carry_on(self, s: _TrackState, k: int, prev_gray: np.ndarray, gray: np.ndarray,
                  blurred: np.ndarray, new: np.ndarray, is_hidden: np.ndarray, idx: np.ndarray,
                  hidden: np.ndarray) -> None:
        """A carried object's hidden keypoints move on with the mover, or it
        is let go (staying wins, or its colours are lost)."""
        here, ref = new[idx], s.ref_colour[hidden]
        mover = self._motion_over(prev_gray, gray, blurred, here)
        moved = here if mover is None else _apply(mover[0], here)
        vote = self._vote(blurred, here[is_hidden], moved[is_hidden], ref,
                          None if mover is None else mover[1], s.distinct[hidden])
        lost = self._colour_share(blurred, moved[is_hidden], ref) < self.carry_keep_share
        if lost or (vote is not None and vote < -self.carry_release_margin):
            s.carried[k] = False  # Let go (or lost): it stays.
        else:
            new[hidden] = moved[is_hidden]

    def _pick_up(self, s: _TrackState, k: int, prev_gray: np.ndarray, gray: np.ndarray,
                 blurred: np.ndarray, new: np.ndarray, is_hidden: np.ndarray, idx: np.ndarray,
                 hidden: np.ndarray) -> None:
        """A still object's moving hypothesis moves on with the mover; it wins
        (the object is carried from here) where it keeps clearly more of the
        object's colours and the table shows where the object stood."""
        here, ref = new[idx], s.ref_colour[hidden]
        guess = here if s.carry_uv[k] is None else s.carry_uv[k]
        mover = self._motion_over(prev_gray, gray, blurred, guess)
        if mover is not None:
            guess = _apply(mover[0], guess)
        vote = self._vote(blurred, here[is_hidden], guess[is_hidden], ref,
                          None if mover is None else mover[1], s.distinct[hidden])
        wins = vote is not None and vote >= self.carry_vote_margin
        if wins and self._like(_sample(blurred, here[is_hidden]), s.around[k]).mean() \
                >= self.carry_table_share:
            new[hidden] = guess[is_hidden]
            s.carried[k], s.carry_uv[k] = True, None
        elif vote is None or vote < -self.carry_vote_margin or (mover is None and vote <= 0):
            s.carry_uv[k] = None  # Started afresh where it stands.
        else:
            s.carry_uv[k] = guess

    def _surroundings(self, blurred: np.ndarray, uv0: np.ndarray,
                      object_index: np.ndarray) -> list[np.ndarray]:
        """Per object, (M, 3) first-frame colours of a band ``carry_margin``
        px wide round its keypoints' box (at most 150 of them): the table
        about it."""
        H, W = blurred.shape[:2]
        out = []
        for k in range(int(object_index.max()) + 1 if len(object_index) else 0):
            idx = np.nonzero(object_index == k)[0]
            if len(idx) == 0:
                out.append(np.zeros((0, 3), np.float32))
                continue
            lo, hi = uv0[idx].min(axis=0) - 3, uv0[idx].max(axis=0) + 3
            m = self.carry_margin
            g = np.stack(np.meshgrid(np.arange(lo[0] - m, hi[0] + m, 3), np.arange(lo[1] - m, hi[1] + m, 3)),
                         axis=-1).reshape(-1, 2)
            band = g[~np.all((g >= lo) & (g <= hi), axis=1)]
            band = band[(band[:, 0] >= 0) & (band[:, 0] <= W - 1) & (band[:, 1] >= 0) & (band[:, 1] <= H - 1)]
            out.append(_sample(blurred, band[:: max(1, len(band) // 150)]))
        return out

    def _like(self, colours: np.ndarray, palette: np.ndarray) -> np.ndarray:
        """(N,) whether each of ``colours`` (N, 3) is the surface of at least
        ``carry_mover_like`` of ``palette`` (M, 3) (``_same_surface``)."""
        if len(palette) == 0 or len(colours) == 0:
            return np.zeros(len(colours), bool)
        N, M = len(colours), len(palette)
        same = _same_surface(np.tile(palette, (N, 1)), np.repeat(colours, M, axis=0),
                             self.colour_threshold).reshape(N, M)
        return same.mean(axis=1) >= self.carry_mover_like

    def _vote(self, blurred: np.ndarray, here: np.ndarray, moved: np.ndarray, ref: np.ndarray,
              mover_colours: np.ndarray | None, distinct: np.ndarray | None = None) -> float | None:
        """(the share of keypoints on their first-frame colours ``ref``
        (N, 3) at ``moved`` (N, 2) px) - (that share at ``here``), over the
        keypoints that are ``distinct`` (N,) from their surroundings and
        whose colour is not the mover's (``mover_colours`` (M, 3): a
        ``carry_mover_like`` share of them the same surface), at most 0 where the moved share is
        under ``carry_min_share``; None when too few keypoints vote (under
        ``carry_min_share`` of them, or 3)."""
        voters = np.ones(len(ref), bool) if distinct is None else distinct.copy()
        if mover_colours is not None and len(mover_colours):
            voters &= ~self._like(ref, mover_colours)
        if voters.sum() < max(3, self.carry_min_share * len(ref)):
            return None
        share_moved = self._colour_share(blurred, moved[voters], ref[voters])
        gain = share_moved - self._colour_share(blurred, here[voters], ref[voters])
        # Under carry_min_share the moved hypothesis may lose, never win.
        return gain if share_moved >= self.carry_min_share else min(gain, 0.0)

    def _motion_over(self, prev_gray: np.ndarray, gray: np.ndarray, blurred: np.ndarray,
                     uv: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """(the 2x3 image translation, the median of the corner features
        that move more than ``carry_min_motion`` px from ``prev_gray`` to
        ``gray`` in the box about ``uv`` (N, 2) px padded by ``carry_margin``
        (a hand's turn in one frame is small), (M, 3) the blurred colours
        where those features are now); None when fewer than
        ``carry_min_features`` move."""
        H, W = gray.shape
        lo = np.maximum(np.floor(uv.min(axis=0)) - self.carry_margin, 0).astype(int)
        hi = np.minimum(np.ceil(uv.max(axis=0)) + self.carry_margin, [W - 1, H - 1]).astype(int)
        if np.any(hi - lo < 4):
            return None
        mask = np.zeros_like(prev_gray)
        mask[lo[1]:hi[1] + 1, lo[0]:hi[0] + 1] = 255
        corners = cv2.goodFeaturesToTrack(prev_gray, 80, 0.01, 4, mask=mask)
        if corners is None or len(corners) < self.carry_min_features:
            return None
        p0 = corners.reshape(-1, 2)
        p1, ok = self._flow(prev_gray, gray, p0)
        moving = ok & (np.linalg.norm(p1 - p0, axis=1) > self.carry_min_motion)
        if moving.sum() < self.carry_min_features:
            return None
        shift = np.median(p1[moving] - p0[moving], axis=0)
        A = np.array([[1.0, 0.0, shift[0]], [0.0, 1.0, shift[1]]])
        return A, _sample(blurred, p1[moving])

    def _colour_share(self, blurred: np.ndarray, uv: np.ndarray, reference: np.ndarray) -> float:
        """The share of pixels ``uv`` (N, 2) that lie inside the image and
        show their ``reference`` colour (``_same_surface``); 0 for none."""
        H, W = blurred.shape[:2]
        inside = (uv[:, 0] >= 0) & (uv[:, 0] <= W - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= H - 1)
        if not inside.any():
            return 0.0
        same = _same_surface(_sample(blurred, uv[inside]), reference[inside], self.colour_threshold)
        return float(same.sum()) / len(uv)

    def _move_objects(self, s: _TrackState, t: int, new: np.ndarray, seen: np.ndarray,
                      object_index: np.ndarray, depth: np.ndarray, K: np.ndarray,
                      hand: np.ndarray | None, up_C: np.ndarray | None,
                      object_clouds: list[np.ndarray] | None) -> None:
        """Every object's motion at frame t, with depth (``new`` and ``seen``
        updated in place)."""
        n_obj = len(s.released)
        # One hand carries one object at a time: while one moves, a
        # still one is not picked up by the hand (an arm carrying a
        # part past a bottle does not carry the bottle too).
        carrying = [t >= 2 and not np.allclose(s.X[j, t - 1], s.X[j, t - 2]) for j in range(n_obj)]
        for k in range(n_obj):
            idx = np.nonzero(object_index == k)[0]
            others_carried = any(carrying[j] for j in range(n_obj) if j != k)
            cloud0 = object_clouds[k] if object_clouds is not None else None
            self._move_object(s, k, t, idx, new, seen, depth, K, hand, up_C, cloud0, others_carried)

    def _move_object(self, s: _TrackState, k: int, t: int, idx: np.ndarray, new: np.ndarray,
                     seen: np.ndarray, depth: np.ndarray, K: np.ndarray, hand: np.ndarray | None,
                     up_C: np.ndarray | None, cloud0: np.ndarray | None, others_carried: bool) -> None:
        """Object ``k``'s motion at frame t (its keypoints ``idx``): fitted
        to its seen points, or, hidden in a hand that holds it, the hand's."""
        X_prev = s.X[k, t - 1]
        X_prev2 = s.X[k, t - 2] if t >= 2 else X_prev
        at_rest = np.allclose(X_prev, X_prev2)
        may_move = True
        if hand is not None and at_rest:
            hand_near = _near(hand, s.p_C[t - 1, idx], self.hand_reach)
            if not hand_near:
                s.released[k] = False
            # A still object may move only with the hand near it,
            # and not again right after being set down: the hand
            # that let go of it must leave before it can pick it
            # up again (a hand letting go drags points along).
            may_move = hand_near and not s.released[k]
        touching = hand is not None and _near(hand, s.p_C[t - 1, idx], self.grip_contact)
        s.X[k, t], seen[idx], s.p_C[t, idx], new[idx] = self._rigid_step(
            X_prev, X_prev2, s.p0[idx], new[idx], seen[idx], depth, K, may_move)
        s.held_frames[k] = s.held_frames[k] + 1 if touching else 0
        # A grasp holds the object a while before lifting it; an
        # arm brushing past does not.
        gripped = s.held_frames[k] >= self.grasp_frames or not at_rest
        # A hand picks up what it came to: an object hidden long
        # before the hand arrived (behind another object) is not
        # what it lifts.
        if at_rest and t - s.last_seen[k] > s.held_frames[k] + self.grasp_frames:
            gripped = False
        if (hand is not None and s.hand_prev is not None and up_C is not None and may_move
                and gripped and not (at_rest and others_carried) and np.array_equal(s.X[k, t], X_prev)
                and seen[idx].sum() < 4):
            self._carry_in_hand(s, k, t, idx, new, X_prev, at_rest, depth, K, hand, up_C, cloud0)
        if seen[idx].sum() >= 4:
            s.last_seen[k] = t
        self._settle(s, k, t, idx, X_prev)

    def _carry_in_hand(self, s: _TrackState, k: int, t: int, idx: np.ndarray, new: np.ndarray,
                       X_prev: np.ndarray, at_rest: bool, depth: np.ndarray, K: np.ndarray,
                       hand: np.ndarray, up_C: np.ndarray, cloud0: np.ndarray | None) -> None:
        """The object is hidden in the hand: it moves with the hand (if the
        hand moves it), corrected by ICP of ``cloud0`` against the depth."""
        X_hand = _follow_hand(s.hand_prev, hand, s.p_C[t - 1, idx], up_C, at_rest, self.grip_contact)
        if X_hand is None:
            return
        s.X[k, t] = X_hand @ X_prev
        if cloud0 is not None:
            s.X[k, t] = _refine_on_depth(s.X[k, t], cloud0, depth, K, hand)
        Xk = s.X[k, t]
        s.p_C[t, idx] = (Xk[:3, :3] @ s.p0[idx].T).T + Xk[:3, 3]
        new[idx] = project(s.p_C[t, idx], K)

    def _settle(self, s: _TrackState, k: int, t: int, idx: np.ndarray, X_prev: np.ndarray) -> None:
        """Counts the frames object ``k`` has not moved; after
        ``settle_frames`` it is at rest there, set down if it was carried."""
        if np.array_equal(s.X[k, t], X_prev):
            s.still_frames[k] += 1
            travel = np.linalg.norm(s.p_C[t, idx] - s.rest_points[idx], axis=1).mean()
            if s.still_frames[k] == self.settle_frames:
                # It has come to rest: set down, if it was carried.
                s.released[k] = travel > self.carried_distance
                s.rest_points[idx] = s.p_C[t, idx]
        else:
            s.still_frames[k] = 0


@dc.dataclass
class _TrackState:
    """One tracking run's results so far and its per-object bookkeeping."""

    uv: np.ndarray
    """(T, N, 2) keypoint pixels."""
    vis: np.ndarray
    """(T, N) whether each keypoint is seen."""
    p_C: np.ndarray | None
    """(T, N, 3) camera-frame keypoint positions, m; None without depth."""
    X: np.ndarray | None
    """(n_objects, T, 4, 4) each object's motion X_C0C; None without depth."""
    released: np.ndarray
    """(n_objects,) set down and not yet left by the hand."""
    still_frames: np.ndarray
    """(n_objects,) frames since the object last moved."""
    held_frames: np.ndarray
    """(n_objects,) frames the hand has touched the object."""
    last_seen: np.ndarray
    """(n_objects,) the last frame with 4 or more of its keypoints seen."""
    ref_colour: np.ndarray | None = None
    """(N, 3) each keypoint's first-frame colour (blurred RGB)."""
    trackable: np.ndarray | None = None
    """(N,) whether each keypoint lies on enough texture to track."""
    p0: np.ndarray | None = None
    """(N, 3) first-frame keypoint positions, camera frame, m."""
    rest_points: np.ndarray | None = None
    """(N, 3) where each object's keypoints last came to rest, m."""
    hand_prev: np.ndarray | None = None
    """(M, 3) the hand's points in the previous frame, m."""
    carried: np.ndarray | None = None
    """(n_objects,) without depth: moving with what moves over it
    (``_TrackerBase._follow_movers``)."""
    around: list | None = None
    """Per object, without depth: (M, 3) the first-frame colours round it
    (``_TrackerBase._surroundings``)."""
    distinct: np.ndarray | None = None
    """(N,) without depth: whether each keypoint's first-frame colour stands
    out from its object's surroundings (``around``)."""
    carry_uv: list | None = None
    """Per object, without depth: (N_k, 2) where its keypoints would be had
    it moved with what moves over it since it came to rest (None: where it
    stands), px."""

    @staticmethod
    def empty(T: int, N: int, n_obj: int, use_depth: bool) -> _TrackState:
        return _TrackState(np.zeros((T, N, 2), np.float32), np.zeros((T, N), bool),
                           np.zeros((T, N, 3)) if use_depth else None,
                           np.tile(np.eye(4), (n_obj, T, 1, 1)) if use_depth else None,
                           np.zeros(n_obj, bool), np.zeros(n_obj, int), np.zeros(n_obj, int),
                           np.zeros(n_obj, int), carried=np.zeros(n_obj, bool),
                           carry_uv=[None] * n_obj)


def _follow_similarity(s: _TrackState, t: int, new: np.ndarray, seen: np.ndarray,
                       object_index: np.ndarray) -> list[int]:
    """Without depth: each object's hidden keypoints follow a 2D similarity
    fitted (RANSAC) to its seen ones from frame t-1 to t, or stay where they
    were when fewer than ``MIN_SEEN_FRACTION`` of its keypoints are seen (a
    few left uncovered by a passing hand, or taken over by it, are not the
    object's motion) (``new`` updated in place). Returns the objects whose
    hidden keypoints stayed for want of seen ones."""
    left = []
    for k in range(len(s.released)):
        idx = np.nonzero(object_index == k)[0]
        good = idx[seen[idx]]
        hidden = idx[~seen[idx]]
        if len(hidden) == 0:
            continue
        if len(good) >= max(3, MIN_SEEN_FRACTION * len(idx)):
            A, _ = cv2.estimateAffinePartial2D(s.uv[t - 1, good], new[good],
                                               method=cv2.RANSAC,
                                               ransacReprojThreshold=2.0)
        else:
            A = None
        if A is None:
            new[hidden] = s.uv[t - 1, hidden]
            left.append(k)
        else:
            new[hidden] = s.uv[t - 1, hidden] @ A[:, :2].T + A[:, 2]
    return left


MIN_SEEN_FRACTION = 0.25
"""Without depth, an object's hidden keypoints follow its seen ones only
while at least this fraction of its keypoints is seen."""


def _same_surface(colour: np.ndarray, reference: np.ndarray, threshold: float) -> np.ndarray:
    """Whether pixels still show the surface of their first-frame colour:
    the same chromaticity, brighter or darker within a factor of ~2.5 (light
    and shadow change brightness, an occluding hand changes the hue). Dark
    pixels, whose chromaticity is noise, compare by RGB distance."""
    s_now = colour.sum(axis=1) + 1e-3
    s_ref = reference.sum(axis=1) + 1e-3
    chroma = np.linalg.norm(colour / s_now[:, None] - reference / s_ref[:, None], axis=1)
    ratio = s_now / s_ref
    bright = (s_ref > 90) & (s_now > 45)
    ok_bright = (chroma < 0.06) & (ratio > 0.4) & (ratio < 2.5)
    ok_dark = np.linalg.norm(colour - reference, axis=1) < threshold
    return np.where(bright, ok_bright, ok_dark)


def _refine_on_depth(X: np.ndarray, cloud0: np.ndarray, depth: np.ndarray, K: np.ndarray,
                     hand: np.ndarray) -> np.ndarray:
    """Corrects an object pose estimated from the hand by ICP of the object's
    first-frame surface against what the depth image shows of it (hand points
    left out). Small corrections only (under 1.5 cm and 8 degrees)."""
    from scipy.spatial import cKDTree

    if len(cloud0) < 30:
        return X
    model = (X[:3, :3] @ cloud0.T).T + X[:3, 3]
    uv = project(model, K)
    H, W = depth.shape
    u0, v0 = np.clip(uv.min(axis=0) - 10, 0, [W - 1, H - 1]).astype(int)
    u1, v1 = np.clip(uv.max(axis=0) + 10, 0, [W - 1, H - 1]).astype(int)
    vv, uu = np.mgrid[v0:v1 + 1:2, u0:u1 + 1:2]
    z = depth[vv, uu].ravel()
    ok = z > 0
    scene = backproject(uu.ravel()[ok], vv.ravel()[ok], z[ok], K)
    if len(hand) and len(scene):
        d_hand, _ = cKDTree(hand).query(scene, k=1)
        scene = scene[d_hand > 0.008]
    if len(scene) < 60:
        return X
    d_model, _ = cKDTree(model).query(scene, k=1)
    scene = scene[d_model < 0.02]
    if len(scene) < 60:
        return X
    C, fitness = icp_point_to_point(model, scene, 0.01, np.eye(4), 20)
    angle = rotation_angle(C)
    centre = model.mean(axis=0)
    move = np.linalg.norm(C[:3, :3] @ centre + C[:3, 3] - centre)
    if fitness > 0.4 and move < 0.015 and angle < np.radians(8):
        return C @ X
    return X


def _follow_hand(hand_prev: np.ndarray, hand: np.ndarray, object_points: np.ndarray,
                 up_C: np.ndarray, at_rest: bool, contact: float) -> np.ndarray | None:
    """The translation (4x4) of the hand near an object from one frame to the
    next, if the hand touches the object and moves it: a still object only by
    a lift (at least 2 mm up), a moving one by any motion of 2 mm or more."""
    if len(hand) < 30 or len(hand_prev) < 30 or len(object_points) == 0:
        return None
    from scipy.spatial import cKDTree

    d, _ = cKDTree(object_points).query(hand, k=1)
    if d.min() > (contact if at_rest else 2 * contact):
        return None
    centre = object_points.mean(axis=0)
    near_now = hand[np.linalg.norm(hand - centre, axis=1) < 0.12]
    near_prev = hand_prev[np.linalg.norm(hand_prev - centre, axis=1) < 0.12]
    if len(near_now) < 30 or len(near_prev) < 30:
        return None
    delta = np.median(near_now, axis=0) - np.median(near_prev, axis=0)
    if (at_rest and float(np.dot(delta, up_C)) < 0.002) or np.linalg.norm(delta) < 0.002:
        return None
    X = np.eye(4)
    X[:3, 3] = delta
    # Refine to the hand's rigid motion (rotation too) by ICP of its surface.
    R, fitness = icp_point_to_point(near_prev, near_now, 0.01, X, 15)
    # A hand turns a few degrees per frame at most.
    if fitness > 0.5 and rotation_angle(R) < np.radians(8):
        # Rotate about the hand's centre, not the camera's.
        c = np.median(near_prev, axis=0)
        X = np.eye(4)
        X[:3, :3] = R[:3, :3]
        X[:3, 3] = (R[:3, :3] @ -c + c) + delta
    return X


def _near(a: np.ndarray, b: np.ndarray, distance: float) -> bool:
    """Whether some point of ``a`` lies within ``distance`` of some point of ``b``."""
    if len(a) == 0 or len(b) == 0:
        return False
    from scipy.spatial import cKDTree

    d, _ = cKDTree(a).query(b, k=1, distance_upper_bound=distance)
    return bool(np.isfinite(d).any())


def _apply(A: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Pixels ``uv`` (N, 2) moved by the 2x3 image transform ``A``."""
    return uv @ A[:, :2].T + A[:, 2]


def _sample(image: np.ndarray, uv: np.ndarray) -> np.ndarray:
    H, W = image.shape[:2]
    u = np.clip(np.round(uv[:, 0]).astype(int), 0, W - 1)
    v = np.clip(np.round(uv[:, 1]).astype(int), 0, H - 1)
    return image[v, u]


class LucasKanadeTracker(_TrackerBase):
    """Pyramidal Lucas-Kanade (OpenCV) with a forward-backward check."""

    def __init__(self, window: int = 21, levels: int = 3, **kwargs):
        super().__init__(**kwargs)
        self.params = dict(winSize=(window, window), maxLevel=levels,
                           criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01))

    def _flow(self, prev_gray, gray, uv):
        p = uv.reshape(-1, 1, 2).astype(np.float32)
        fwd, st1, _ = cv2.calcOpticalFlowPyrLK(prev_gray, gray, p, None, **self.params)
        bwd, st2, _ = cv2.calcOpticalFlowPyrLK(gray, prev_gray, fwd, None, **self.params)
        fb = np.linalg.norm(bwd.reshape(-1, 2) - uv, axis=1)
        ok = (st1.ravel() == 1) & (st2.ravel() == 1) & (fb < self.fb_threshold)
        return fwd.reshape(-1, 2), ok


class DenseFlowTracker(_TrackerBase):
    """Farneback dense optical flow (the Dense-Correspondence baseline),
    computed at half resolution, with a forward-backward check."""

    def __init__(self, scale: float = 0.5, **kwargs):
        super().__init__(**kwargs)
        self.scale = scale

    def _dense(self, a, b):
        a = cv2.resize(a, None, fx=self.scale, fy=self.scale, interpolation=cv2.INTER_AREA)
        b = cv2.resize(b, None, fx=self.scale, fy=self.scale, interpolation=cv2.INTER_AREA)
        return cv2.calcOpticalFlowFarneback(a, b, None, 0.5, 3, 15, 3, 5, 1.2, 0) / self.scale

    def _flow(self, prev_gray, gray, uv):
        fwd_field = self._dense(prev_gray, gray)
        bwd_field = self._dense(gray, prev_gray)
        fwd = uv + _bilinear(fwd_field, uv * self.scale)
        back = fwd + _bilinear(bwd_field, fwd * self.scale)
        ok = np.linalg.norm(back - uv, axis=1) < self.fb_threshold
        return fwd.astype(np.float32), ok


def _bilinear(field: np.ndarray, uv: np.ndarray) -> np.ndarray:
    H, W = field.shape[:2]
    map_x = np.clip(uv[:, 0], 0, W - 1).astype(np.float32).reshape(-1, 1)
    map_y = np.clip(uv[:, 1], 0, H - 1).astype(np.float32).reshape(-1, 1)
    out = cv2.remap(field, map_x, map_y, cv2.INTER_LINEAR)
    return out.reshape(-1, 2)


TRACKERS = {"lk": LucasKanadeTracker, "dense": DenseFlowTracker}
