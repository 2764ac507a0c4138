"""The RGB-only tracker (no depth) on made-up videos: an evenly coloured
object, whose keypoints have no texture to track, moves with the hand that
carries it and stays where a passing hand leaves it
(``perception.tracking._TrackerBase._follow_movers``)."""

import cv2
import numpy as np

from orion_drake.perception.tracking import LucasKanadeTracker

DISC = np.array([60.0, 70.0])
"""The disc's first-frame centre (u, v), px."""
RADIUS = 15


class _HandAndDisc:
    """A dark green disc of one flat colour on a grey textured table, and a
    textured skin-coloured hand (a 34 x 44 px patch) that comes in from the
    right over the disc's right side and, when ``carries``, takes the disc
    40 px right and 20 px down, lets it go and leaves upwards; otherwise it
    goes on over the disc and away, the disc left where it stood."""

    def __init__(self, carries: bool):
        rng = np.random.default_rng(3)
        grey = cv2.GaussianBlur((rng.random((160, 220)) * 120 + 70).astype(np.uint8), (5, 5), 0)
        self.table = np.repeat(grey[..., None], 3, axis=2)
        shade = cv2.GaussianBlur(rng.random((44, 34)), (3, 3), 0)
        skin = np.array([225.0, 170.0, 140.0])
        self.hand = np.clip(skin * (0.6 + 0.5 * shade[..., None]), 0, 255).astype(np.uint8)
        self.carries = carries
        self.num_frames = 64
        self.has_depth = False

    def poses(self, t: int) -> tuple[np.ndarray, np.ndarray]:
        """(the disc's centre, the hand's top-left corner) at frame t, px."""
        grip = DISC + [6.0, -22.0]                 # over the disc's right side
        start = grip + [60.0, 0.0]
        carry = np.array([40.0, 20.0])
        if t < 10:                                  # comes in
            return DISC, start + (grip - start) * t / 10
        if t < 18:                                  # closes on it
            return DISC, grip
        if not self.carries:                        # goes on over it and away
            return DISC, grip + [-6.0 * (t - 18), 0.0]
        if t < 38:                                  # carries it
            s = (t - 18) / 20
            return DISC + s * carry, grip + s * carry
        if t < 46:                                  # lets go
            return DISC + carry, grip + carry
        return DISC + carry, grip + carry + [0.0, -5.0 * (t - 46)]   # leaves

    def frames(self):
        for t in range(self.num_frames):
            img = self.table.copy()
            centre, corner = self.poses(t)
            cv2.circle(img, tuple(int(round(c)) for c in centre), RADIUS, (20, 90, 30), -1)
            u, v = (int(round(c)) for c in corner)
            h, w = self.hand.shape[:2]
            u0, v0, u1, v1 = max(u, 0), max(v, 0), min(u + w, img.shape[1]), min(v + h, img.shape[0])
            if u1 > u0 and v1 > v0:
                img[v0:v1, u0:u1] = self.hand[v0 - v:v1 - v, u0 - u:u1 - u]
            yield t, img, None


def _disc_keypoints() -> np.ndarray:
    g = np.stack(np.meshgrid(np.arange(-10, 11, 4.0), np.arange(-10, 11, 4.0)), -1).reshape(-1, 2)
    return (DISC + g[np.linalg.norm(g, axis=1) < RADIUS - 3]).astype(np.float32)


def _track(carries: bool):
    demo = _HandAndDisc(carries)
    uv0 = _disc_keypoints()
    tracks = LucasKanadeTracker().track(demo, uv0, np.zeros(len(uv0), int), np.eye(3))
    return demo, np.median(tracks.uv, axis=1)   # (T, 2) the keypoints' median


def test_an_evenly_coloured_object_goes_with_the_hand_that_carries_it():
    demo, median = _track(carries=True)
    at_rest = demo.poses(45)[0]
    assert np.linalg.norm(median[45] - at_rest) < 8.0, median[45]
    # Let go, it stays while the hand leaves.
    assert np.linalg.norm(median[-1] - median[45]) < 4.0, median[-1]
    # Before the hand lifts it, it has not moved.
    assert np.linalg.norm(median[17] - DISC) < 3.0


def test_a_hand_passing_over_an_evenly_coloured_object_leaves_it():
    _, median = _track(carries=False)
    assert np.linalg.norm(median - DISC, axis=1).max() < 3.0


def test_the_mover_rule_can_be_turned_off():
    demo = _HandAndDisc(True)
    uv0 = _disc_keypoints()
    tracker = LucasKanadeTracker()
    tracker.carry_vote_margin = -1.0
    tracks = tracker.track(demo, uv0, np.zeros(len(uv0), int), np.eye(3))
    assert np.linalg.norm(np.median(tracks.uv[45], axis=0) - DISC) < 3.0
