"""Placement: how a warped step ends, as an ordered list of small rules.

Each rule is a dataclass (its fields are its settings) with two hooks, both
the identity unless the rule overrides them:

- ``adjust_goal(S, G, context) -> G``: the target keypoints' goal G (K, 3; W,
  m), given their start S, before Algorithm 3/4 warps the demo path onto them;
- ``adjust_carry(carry, context) -> carry``: the carry's tool poses X_WG (the
  first is the grasp, the last the release) after the grasp is placed.

The policy applies the goal hooks of ``PlacementConfig.rules`` in order, then,
for each grasp it tries, the carry hooks in order. A new rule is a new
dataclass here and one more member of ``PlacementRule``; the others are not
touched. Frames: W world (table top z = 0).
"""


import dataclasses as dc
import typing

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from scipy.spatial import cKDTree

from orion_drake.geometry import kabsch


@dc.dataclass
class PlacementContext:
    """What the rules know of the step: the scene as the robot sees it now."""

    target_points_W: np.ndarray
    """(N, 3) the observed target cloud, standing on the table now, W, m."""
    reference_points_W: np.ndarray | None = None
    """(N, 3) the observed reference cloud, W, m (None: the step has none)."""
    obstacles_W: np.ndarray | None = None
    """(N, 3) the other objects the robot sees, W, m."""
    release: bool = True
    """Whether the hand lets go at the step's end (False: pouring)."""
    ends_in_contact: bool = False
    """Whether the plan's final keyframe of the step has the target touching the reference."""
    ends_inside: bool = False
    """Whether the demo sets the target into the reference (its bottom below
    the reference's top, over it: a pot into a vase), which the goal's
    height relative to the reference does not carry over to another instance."""

    coarse_path: bool = False
    """Whether the demo's path is known coarsely (a plan lifted from an
    RGB-only video): near the goal it may run low over the reference's edge."""

    def releases_at_reference(self) -> bool:
        """Whether the step lets go of the target at a reference the robot sees."""
        return self.release and self.reference_points_W is not None


def footprint(points_W: np.ndarray) -> tuple[np.ndarray, float]:
    """(the (2,) middle of a cloud's x-y extent (robust 2nd-98th
    percentiles), half its larger side: the footprint's radius), W, m."""
    P = np.asarray(points_W, float)
    lo, hi = np.percentile(P[:, :2], 2, axis=0), np.percentile(P[:, :2], 98, axis=0)
    return 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo))


def footprint_centre(points_W: np.ndarray) -> np.ndarray:
    """(3,) the centre of a cloud's footprint on the table: the middle of
    its x-y extent (``footprint``), z = 0, m. The visible surface's
    centroid leans towards the camera; the footprint's middle does much
    less."""
    return np.array([*footprint(points_W)[0], 0.0])


def ends_touching(plan, step, k1: int) -> bool:
    """Whether the step's target touches its reference at the step's end
    keyframe (``k1``): a contact of the two in that keyframe's OOG."""
    ids = {step.target, step.reference}
    return step.reference is not None and \
        any(set(c) == ids for c in plan.oogs[k1].object_contacts)


def ends_inside(plan, step, k1: int, depth: float) -> bool:
    """Whether the demo sets the step's target into its reference (``plan``:
    a ``ManipulationPlan``, ``step`` one of its steps): at the step's end
    keyframe (``k1``) the target's bottom (its 2nd height
    percentile) lies more than ``depth`` m below the reference's top (its
    98th), over its footprint (their footprint centres closer than the
    reference's footprint radius)."""
    if step.reference is None:
        return False
    g = plan.oogs[k1]
    T, R = g.object(step.target).points_W, g.object(step.reference).points_W
    if len(T) == 0 or len(R) == 0:
        return False
    middle, radius = footprint(R)
    over = np.linalg.norm(footprint(T)[0] - middle) < radius
    return bool(over and np.percentile(T[:, 2], 2) < np.percentile(R[:, 2], 98) - depth)


@dc.dataclass
class Carry:
    """The carry as the joint plan will follow it."""

    waypoints: list[RigidTransform]
    """X_WG of the tool from the grasp (first) to the release (last)."""
    settle_s: float = 0.0
    """Wait (s) at the last-but-one pose before the final move."""
    final_speed: float | None = None
    """Tool speed (m/s) of the final move (None: the carry speed)."""


class _Rule:
    """The hooks' identity defaults."""

    def adjust_goal(self, S: np.ndarray, G: np.ndarray, context: PlacementContext) -> np.ndarray:
        return G

    def adjust_carry(self, carry: Carry, context: PlacementContext) -> Carry:
        return carry


# -- rest on the reference -----------------------------------------------------

@dc.dataclass
class RestOnReference(_Rule):
    """When the step ends with the target touching the reference (and let go),
    the goal keypoints are corrected so that the target rests on the
    reference: a tilt below ``max_tilt_deg`` is tracking noise and removed (the
    turn about z kept), and the goal is raised or lowered so that the target's
    bottom meets the reference's highest surface under it that is not above
    the registered goal bottom by more than ``support_tolerance``."""

    max_tilt_deg: float = 28.0
    """deg."""
    support_tolerance: float = 0.01
    """m."""
    footprint: float = 0.01
    """Reference points within this (m, horizontal) of the target's footprint are under it."""
    core: float = 0.5
    """The support is what lies under this share of the footprint about its
    middle (the whole footprint when too few points lie there): a wall round
    the place (a slot's coaming) is not what the target stands on."""

    def adjust_goal(self, S, G, context):
        if not (context.ends_in_contact and context.releases_at_reference()):
            return G
        return rest_on(S, G, context.target_points_W, context.reference_points_W,
                       self.max_tilt_deg, self.support_tolerance, self.footprint, self.core)


def rest_on(S: np.ndarray, G: np.ndarray, target_W: np.ndarray, reference_W: np.ndarray,
            max_tilt_deg: float, support_tolerance: float = 0.01,
            footprint: float = 0.01, core: float = 1.0) -> np.ndarray:
    """The goal keypoints G (K, 3; W, m) of ``RestOnReference``, for a target
    that rests on the table (z = 0) now with keypoints S and cloud ``target_W``."""
    c_S, c_G = S.mean(axis=0), G.mean(axis=0)
    R = kabsch(S, G).rotation().matrix()
    if tilt_deg(R) < max_tilt_deg:
        G = (S - c_S) @ RotationMatrix.MakeZRotation(yaw_part(R)).matrix().T + c_G
    moved = target_W[:, :2] - c_S[:2] + c_G[:2]
    bottom_goal = c_G[2] - c_S[2]  # The target's bottom is at z = 0 now.
    low = reference_W[:, 2] < bottom_goal + support_tolerance
    under = None
    for share in (core, 1.0):
        d, _ = cKDTree(_shrunk(moved, share)).query(reference_W[:, :2], k=1)
        under = reference_W[(d < footprint * share) & low]
        if len(under) >= 10:
            break
    if len(under) < 10:
        return G
    return G + [0.0, 0.0, support_height(under[:, 2]) - bottom_goal]


def support_height(z: np.ndarray, layer: float = 0.003, min_share: float = 0.25) -> float:
    """The height (m) of the highest surface among the heights ``z`` (m) of
    the points under a footprint: of the ``layer``-thick slices holding at
    least ``min_share`` of them, the highest one's median, taken again over
    the points within ``layer`` of it; a wall spreads its points over many
    slices. The 90th percentile of all when no slice holds that many."""
    z = np.asarray(z, float)
    slices = np.floor((z - z.min()) / layer).astype(int)
    full = np.nonzero(np.bincount(slices) >= min_share * len(z))[0]
    if len(full) == 0:
        return float(np.percentile(z, 90))
    middle = float(np.median(z[slices == full.max()]))
    return float(np.median(z[np.abs(z - middle) < layer]))


def _shrunk(xy: np.ndarray, share: float) -> np.ndarray:
    """The points (N, 2) drawn towards the middle of their extent
    (``footprint_centre``) to ``share`` of it."""
    middle = footprint_centre(xy)[:2]
    return middle + share * (xy - middle)


def yaw_part(R: np.ndarray) -> float:
    """The rotation about z nearest to R (its tilt removed), rad."""
    return float(np.arctan2(R[1, 0] - R[0, 1], R[0, 0] + R[1, 1]))


def tilt_deg(R: np.ndarray) -> float:
    """The angle (deg) between R's z axis and the world's."""
    return float(np.degrees(np.arccos(np.clip(R[2, 2], -1.0, 1.0))))


# -- into the reference's opening -------------------------------------------------

@dc.dataclass
class IntoOpening(_Rule):
    """When the demo sets the target into the reference
    (``PlacementContext.ends_inside``), the goal is moved to the observed
    reference's opening nearest to it, within ``search`` m (xy; another
    instance's opening need not be where the demo's was: the search covers a
    vase's footprint): a place where
    the target's footprint (its radius plus ``clearance``) covers no
    reference point higher than ``floor_height`` above the lowest point
    there, and which reference points higher than that (walls) surround on
    at least ``min_wall_sides`` of four sides within ``wall_band`` m, leaving
    no gap wider than ``max_wall_gap_deg`` (a straight wall, a plate's rib,
    leaves one wider than half a turn); its bottom is set on that floor. A
    goal where none is found is kept."""

    search: float = 0.15
    """How far from the demo's goal an opening is looked for, m."""
    clearance: float = 0.003
    """Added to the target's footprint radius, m."""
    floor_height: float = 0.012
    """What stands higher than this above the lowest point under the target is a wall, m."""
    wall_band: float = 0.03
    """Walls count within this of the target's footprint, m."""
    min_wall_sides: int = 3
    """Of the four sides (quarters of the turn about the place), how many must have walls."""
    max_wall_gap_deg: float = 160.0
    """The widest turn about the place without a wall, deg."""
    grid_step: float = 0.003
    """Step of the grid of places tried, m."""

    def adjust_goal(self, S, G, context):
        return self._into(S, G, context) if context.ends_inside and context.releases_at_reference() else G

    def _into(self, S, G, context):
        """G moved into the opening found, or G."""
        P = np.asarray(context.target_points_W, float)
        footprint_now, radius = footprint(P)
        shift = G.mean(axis=0) - S.mean(axis=0)  # The target stands on the table now.
        radius += self.clearance
        found = find_opening(footprint_now + shift[:2], radius, context.reference_points_W, self)
        if found is None:
            return G
        centre_xy, floor = found
        return G + [*(centre_xy - footprint_now - shift[:2]), floor - shift[2]]


def find_opening(start_xy: np.ndarray, radius: float, reference_W: np.ndarray,
                 rule: IntoOpening) -> tuple[np.ndarray, float] | None:
    """(the xy (2,) of the middle of the opening nearest ``start_xy``, its
    floor's height m) as ``IntoOpening`` defines it for a footprint of
    ``radius`` m, or None (W, m)."""
    R = np.asarray(reference_W, float)
    tree = cKDTree(R[:, :2])
    start = np.asarray(start_xy, float)
    lo = np.maximum(R[:, :2].min(axis=0), start - rule.search)
    hi = np.minimum(R[:, :2].max(axis=0), start + rule.search)
    grid = [np.array([x, y]) for x in np.arange(lo[0], hi[0] + 1e-9, rule.grid_step)
            for y in np.arange(lo[1], hi[1] + 1e-9, rule.grid_step)]
    def floor_if_fits(c):
        inside = tree.query_ball_point(c, radius)
        if len(inside) < 3:
            return None  # Nothing of the reference under it: not an opening.
        floor = float(np.min(R[inside, 2]))
        if float(np.max(R[inside, 2])) > floor + rule.floor_height:
            return None
        ring = [i for i in tree.query_ball_point(c, radius + rule.wall_band)
                if R[i, 2] > floor + rule.floor_height]
        if not ring:
            return None
        angles = np.arctan2(R[ring, 1] - c[1], R[ring, 0] - c[0])
        sides = len(set((((angles + np.pi / 4) // (np.pi / 2)).astype(int) % 4).tolist()))
        enclosed = widest_gap_deg(angles) <= rule.max_wall_gap_deg
        return floor if sides >= rule.min_wall_sides and enclosed else None

    for c in sorted(grid, key=lambda c: float(np.linalg.norm(c - start))):
        if np.linalg.norm(c - start) > rule.search:
            break
        if floor_if_fits(c) is None:
            continue
        # The middle of the places it fits in this opening (the nearest one
        # touches the opening's wall on the goal's side).
        near = [q for q in grid if np.linalg.norm(q - c) <= rule.wall_band]
        fits = [(q, f) for q in near if (f := floor_if_fits(q)) is not None]
        centre = np.mean([q for q, _ in fits], axis=0)
        return centre, float(np.median([f for _, f in fits]))
    return None


def widest_gap_deg(angles: np.ndarray) -> float:
    """The widest turn (deg) about a point between the directions
    ``angles`` (rad) of the points round it; 360 with none."""
    a = np.sort(np.mod(np.asarray(angles, float), 2 * np.pi))
    if len(a) == 0:
        return 360.0
    gaps = np.diff(np.append(a, a[0] + 2 * np.pi))
    return float(np.degrees(gaps.max()))


# -- nothing through the support ----------------------------------------------

@dc.dataclass
class SupportFloor(_Rule):
    """No carry pose below the lower of the grasp and the release heights
    (tracking noise in the demo path can dip into the support)."""

    def adjust_carry(self, carry, context):
        w = carry.waypoints
        floor = min(w[0].translation()[2], w[-1].translation()[2])
        return dc.replace(carry, waypoints=[
            RigidTransform(X.rotation(), [*X.translation()[:2], max(X.translation()[2], floor)])
            for X in w])


# -- within the robot's reach ----------------------------------------------------

@dc.dataclass
class BoundCarry(_Rule):
    """The carry keeps within ``max_detour`` (m, horizontal) of the straight
    line from the grasp to the release and at most ``max_rise`` (m) above
    the higher of the two: a demo path that wandered (a person lifting a mug
    towards themself, or a track that faltered in the hand) is pulled in
    towards the robot's reach; 0: unbounded."""

    max_detour: float = 0.15
    """m."""
    max_rise: float = 0.30
    """m."""

    def adjust_carry(self, carry, context):
        w = carry.waypoints
        bounded = bound_carry(w, self.max_detour, self.max_rise)
        return carry if bounded is w else dc.replace(carry, waypoints=bounded)


def bound_carry(waypoints: list[RigidTransform], max_detour: float,
                max_rise: float) -> list[RigidTransform]:
    """The tool poses X_WG of ``BoundCarry``; ``waypoints`` itself when none moves."""
    a, b = waypoints[0].translation(), waypoints[-1].translation()
    ceiling = max(a[2], b[2]) + max_rise
    d = b[:2] - a[:2]
    length2 = float(d @ d)
    out, moved = [], False
    for X in waypoints:
        p = X.translation().copy()
        s = 0.0 if length2 < 1e-12 else float(np.clip((p[:2] - a[:2]) @ d / length2, 0.0, 1.0))
        q = a[:2] + s * d
        off = p[:2] - q
        if max_detour > 0 and np.linalg.norm(off) > max_detour:
            p[:2] = q + off * max_detour / np.linalg.norm(off)
            moved = True
        if max_rise > 0 and p[2] > ceiling:
            p[2] = ceiling
            moved = True
        out.append(RigidTransform(X.rotation(), p))
    return out if moved else waypoints


# -- clearance over obstacles -------------------------------------------------

@dc.dataclass
class ClearObstacles(_Rule):
    """The carried target passes at least ``clearance`` above the other objects
    the robot sees under its way (within ``footprint``), each pose raised by at
    most ``max_lift``; 0 clearance: the path as it is. A target that is let
    go also passes over the parts of its reference away from its goal
    (``reference_parts_away``: a vase's ears beside its opening) before it
    goes down onto the goal."""

    clearance: float = 0.02
    """m."""
    max_lift: float = 0.15
    """m."""
    footprint: float = 0.015
    """m."""
    reference_margin: float = 0.02
    """Reference points farther than this (m, xy) outside the target's
    footprint at its goal are obstacles on the way (< 0: the reference is
    not one)..."""
    reference_rise: float = 0.01
    """... if they stand more than this (m) above the target's bottom at its
    goal (lower ones are the surface it is set on: a plate)."""

    def adjust_carry(self, carry, context):
        if self.clearance <= 0:
            return carry
        obstacles = [] if context.obstacles_W is None else [context.obstacles_W]
        if context.release and self.reference_margin >= 0 and context.reference_points_W is not None:
            obstacles.append(reference_parts_away(carry.waypoints, context.target_points_W,
                                                  context.reference_points_W, self.reference_margin,
                                                  self.reference_rise))
        obstacles = [o for o in obstacles if len(o)]
        if not obstacles:
            return carry
        return dc.replace(carry, waypoints=clear_obstacles(
            carry.waypoints, context.target_points_W, np.vstack(obstacles), self.clearance,
            self.max_lift, self.footprint))


def reference_parts_away(waypoints: list[RigidTransform], target_W: np.ndarray,
                         reference_W: np.ndarray, margin: float, rise: float = 0.0) -> np.ndarray:
    """(M, 3) the reference points (W, m) farther than ``margin`` m (xy)
    outside the footprint (xy radius about its middle) of the target where
    the carry ``waypoints`` (tool poses X_WG, the first the grasp) set it
    down, and more than ``rise`` m above its bottom there: what the target
    must pass over on its way, not what it lands on."""
    R = np.asarray(reference_W, float)
    if len(target_W) == 0 or len(R) == 0:
        return np.zeros((0, 3))
    at_goal = (waypoints[-1] @ waypoints[0].inverse()).multiply(np.asarray(target_W, float).T).T
    middle, radius = footprint(at_goal)
    away = np.linalg.norm(R[:, :2] - middle, axis=1) > radius + margin
    high = R[:, 2] > np.percentile(at_goal[:, 2], 2) + rise
    return R[away & high]


def above(X: RigidTransform, dz: float) -> RigidTransform:
    """X moved up by dz (m, W)."""
    return RigidTransform(X.rotation(), X.translation() + [0.0, 0.0, dz])


def clear_obstacles(waypoints: list[RigidTransform], target_W: np.ndarray,
                    obstacles_W: np.ndarray, clearance: float, max_lift: float,
                    footprint: float = 0.015) -> list[RigidTransform]:
    """The carry's tool poses X_WG with the ones between the first (the grasp)
    and the last (the release) raised so that the target (``target_W``: its
    cloud at the grasp, carried rigidly) passes ``clearance`` m above the
    obstacle points under it (within ``footprint`` m), by at most ``max_lift``
    m. Each lift also covers its neighbours (the straight moves between
    them); the target goes down onto its goal from straight above the last
    raised pose."""
    if len(waypoints) < 3 or len(target_W) == 0:
        return waypoints
    tree = cKDTree(obstacles_W[:, :2])
    target = target_W[:: max(1, len(target_W) // 200)]
    X_0inv = waypoints[0].inverse()
    lifts = np.zeros(len(waypoints))
    for i in range(1, len(waypoints) - 1):
        P = (waypoints[i] @ X_0inv).multiply(target.T).T
        near = tree.query_ball_point(P[:, :2], footprint)
        idx = np.unique(np.concatenate([np.asarray(n, int) for n in near]))
        if len(idx):
            top = float(obstacles_W[idx, 2].max())
            lifts[i] = np.clip(top + clearance - P[:, 2].min(), 0.0, max_lift)
    if not lifts.any():
        return waypoints
    lifts[1:-1] = np.maximum.reduce([lifts[:-2], lifts[1:-1], lifts[2:]])
    lifts[0] = lifts[-1] = 0.0
    out = [above(X, dz) for X, dz in zip(waypoints[:-1], lifts[:-1])]
    last = waypoints[-1]
    if out[-1].translation()[2] > last.translation()[2] + 1e-3:
        out.append(RigidTransform(last.rotation(), [*last.translation()[:2], out[-1].translation()[2]]))
    return out + [last]


# -- fit among walls -------------------------------------------------------------

@dc.dataclass
class FitAmongWalls(_Rule):
    """Where the reference has walls about the target's goal (its seen points
    more than ``wall_height`` above the target's goal bottom), the goal is
    moved, by at most ``search`` in xy, the least that keeps the target's
    footprint ``clearance`` clear of them (or as clear as can be). A goal
    already that clear is not moved."""

    wall_height: float = 0.007
    """m."""
    search: float = 0.02
    """m."""
    clearance: float = 0.004
    """m."""
    grid_step: float = 0.002
    """Step of the grid of shifts tried, m."""

    def adjust_carry(self, carry, context):
        if not context.release or context.reference_points_W is None:
            return carry
        w = carry.waypoints
        shift = fit_goal_shift(context.target_points_W, w[-1] @ w[0].inverse(),
                               context.reference_points_W, self.wall_height, self.search,
                               self.clearance, self.grid_step)
        if not shift.any():
            return carry
        return dc.replace(carry, waypoints=shift_goal(w, shift))


def _at_goal(target_W: np.ndarray, X_WGoal: RigidTransform) -> tuple[np.ndarray, float]:
    """The target's cloud (standing on the table, z = 0, now) moved by
    ``X_WGoal``, and the height (m, W) of its bottom there: the bottom is
    seldom seen, so its lowest seen point's rise."""
    target_W = np.asarray(target_W, float)
    at_goal = X_WGoal.multiply(target_W.T).T
    return at_goal, float(np.percentile(at_goal[:, 2], 1) - np.percentile(target_W[:, 2], 1))


def fit_goal_shift(target_W: np.ndarray, X_WGoal: RigidTransform, reference_W: np.ndarray,
                   wall_height: float, search: float, clearance: float,
                   step: float = 0.002) -> np.ndarray:
    """The xy shift (m, W) of the goal that keeps the target's footprint at
    its goal (``target_W``, its cloud standing on the table now, moved by
    ``X_WGoal``; the convex hull of its points in xy) at least ``clearance``
    m from the reference's walls there (its points more than ``wall_height``
    m above the target's goal bottom, within ``search`` + ``clearance`` m of
    the footprint), the smallest such shift on a ``step`` grid within
    ``search`` m; where none is that clear, the clearest. Zero when the goal
    is already that clear or there are no walls."""
    from scipy.spatial import ConvexHull, QhullError

    zero = np.zeros(2)
    if reference_W is None or len(reference_W) < 10 or len(target_W) < 10:
        return zero
    at_goal, bottom = _at_goal(target_W, X_WGoal)
    try:
        hull = ConvexHull(at_goal[:, :2])
    except QhullError:
        return zero
    # The hull's edges (n, c), n outward and unit: n . p + c <= 0 inside. A
    # point's largest n . p + c is its signed distance to the polygon (exact
    # inside, and outside where the nearest feature is an edge).
    N, c = hull.equations[:, :2], hull.equations[:, 2]
    walls = np.asarray(reference_W, float)
    walls = walls[walls[:, 2] > bottom + wall_height][:, :2]
    if len(walls) == 0:
        return zero
    D = walls @ N.T + c
    D = D[D.max(axis=1) < search + clearance]
    if len(D) < 10 or D.max(axis=1).min() >= clearance:
        return zero
    g = np.arange(-search, search + step / 2, step)
    shifts = np.array([(x, y) for x in g for y in g if np.hypot(x, y) <= search + 1e-12])
    # A shift s of the footprint moves each wall by -s relative to it.
    free = (D[None, :, :] - (shifts @ N.T)[:, None, :]).max(axis=2).min(axis=1)
    score = np.minimum(free, clearance) - 1e-3 * np.linalg.norm(shifts, axis=1)
    return shifts[int(np.argmax(score))]


def shift_goal(waypoints: list[RigidTransform], shift_xy: np.ndarray) -> list[RigidTransform]:
    """The carry's tool poses with the goal moved by ``shift_xy`` (m, W): each
    pose moves by the share of the path's length it has come (the grasp not
    at all, the release by all of it)."""
    p = np.array([X.translation() for X in waypoints])
    run = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))]
    share = run / run[-1] if run[-1] > 0 else np.linspace(0.0, 1.0, len(p))
    return [RigidTransform(X.rotation(), X.translation() + np.r_[w * np.asarray(shift_xy), 0.0])
            for X, w in zip(waypoints, share)]


# -- insertion straight down ----------------------------------------------------

@dc.dataclass
class StraightDescent(_Rule):
    """A target that is let go ends in a straight descent onto its goal: of
    ``always`` m (0: none), or, when it is set into an opening (the
    reference's rim stands more than ``insertion_depth`` above the target's
    goal bottom within ``insertion_band`` of its footprint), from
    ``insertion_clearance`` above that rim. The arm first waits ``settle_s``
    above the goal; the descent is made at ``speed``. Where the demo's path
    is coarse (``PlacementContext.coarse_path``), the target is lifted
    straight up from the grasp, carried at least ``coarse`` (or the
    insertion's descent, if higher) above the higher of its start and its
    goal, and set down straight (``lift_and_descend``)."""

    insertion_depth: float = 0.006
    """m (0: never an insertion)."""
    insertion_clearance: float = 0.015
    """m."""
    insertion_band: float = 0.02
    """m."""
    always: float = 0.0
    """m."""
    coarse: float = 0.04
    """m: the descent where the demo's path is coarse (``PlacementContext.coarse_path``)."""
    settle_s: float = 0.5
    """s."""
    speed: float = 0.06
    """m/s."""

    def adjust_carry(self, carry, context):
        if not context.release:
            return carry
        w = carry.waypoints
        descent = self.always
        if self.insertion_depth > 0 and context.reference_points_W is not None:
            rim = rim_height(context.target_points_W, w[-1] @ w[0].inverse(),
                             context.reference_points_W, self.insertion_band)
            if rim > self.insertion_depth:
                descent = max(descent, rim + self.insertion_clearance)
        if context.coarse_path and self.coarse > 0:
            return Carry(lift_and_descend(w, max(descent, self.coarse)), self.settle_s, self.speed)
        if descent <= 0:
            return carry
        descended = descend_onto_goal(w, descent)
        if descended is w:
            return carry
        return Carry(descended, self.settle_s, self.speed)


def rim_height(target_W: np.ndarray, X_WGoal: RigidTransform, reference_W: np.ndarray,
               band: float) -> float:
    """How far (m) the reference's rim stands above the target's bottom at
    its goal: ``target_W`` (the target's cloud where it stands on the table,
    z = 0, now) moved by ``X_WGoal``, and the reference's points within
    ``band`` m of that footprint in xy (their 95th height percentile). 0 when
    no reference point is that near."""
    if len(target_W) == 0 or reference_W is None or len(reference_W) == 0:
        return 0.0
    at_goal, bottom = _at_goal(target_W, X_WGoal)
    d, _ = cKDTree(at_goal[:, :2]).query(np.asarray(reference_W, float)[:, :2], k=1)
    near = reference_W[d < band]
    if len(near) < 10:
        return 0.0
    return max(0.0, float(np.percentile(near[:, 2], 95)) - bottom)


def lift_and_descend(waypoints: list[RigidTransform], height: float) -> list[RigidTransform]:
    """The carry's tool poses X_WG lifted straight up ``height`` m above the
    higher of the grasp and the release, kept at least that high, and set
    straight down onto the release."""
    first, last = waypoints[0], waypoints[-1]
    z_top = max(first.translation()[2], last.translation()[2]) + height

    def at_least(X):
        p = X.translation()
        return X if p[2] >= z_top else RigidTransform(X.rotation(), [p[0], p[1], z_top])

    return ([first, at_least(RigidTransform(first.rotation(), [*first.translation()[:2], z_top]))]
            + [at_least(X) for X in waypoints[1:-1]]
            + [RigidTransform(last.rotation(), [*last.translation()[:2], z_top]), last])


def descend_onto_goal(waypoints: list[RigidTransform], height: float) -> list[RigidTransform]:
    """The carry's tool poses X_WG ending in a straight descent of ``height`` m
    onto the last (the release): after the carry's highest pose, none is
    lower than that above the release (a demo path that comes down beside the
    goal and slides in is kept that high), and one straight above it is
    added. The very list given when no pose of the carry is that high (a
    short slide): no descent."""
    if len(waypoints) < 3:
        return waypoints
    last = waypoints[-1]
    z_top = last.translation()[2] + height
    z = np.array([X.translation()[2] for X in waypoints[1:-1]])
    if z.max() < z_top:
        return waypoints
    apex = 1 + int(np.argmax(z))
    out = list(waypoints[:apex + 1])
    for X in waypoints[apex + 1:-1]:
        p = X.translation()
        out.append(X if p[2] >= z_top else RigidTransform(X.rotation(), [p[0], p[1], z_top]))
    out.append(RigidTransform(last.rotation(), [*last.translation()[:2], z_top]))
    return out + [last]


# -- the final lift -----------------------------------------------------------

@dc.dataclass
class FinalLift(_Rule):
    """The final carry pose raised by ``height`` (m), so the target is set
    down rather than pressed into its support."""

    height: float = 0.002
    """m."""

    def adjust_carry(self, carry, context):
        if not self.height:
            return carry
        return dc.replace(carry, waypoints=[*carry.waypoints[:-1],
                                            above(carry.waypoints[-1], self.height)])


PlacementRule = typing.Union[IntoOpening, RestOnReference, SupportFloor, BoundCarry,
                             ClearObstacles, FitAmongWalls, StraightDescent, FinalLift]
"""Any placement rule (the YAML tag is the class name: ``!ClearObstacles {}``)."""


def DEFAULT_RULES() -> list[PlacementRule]:  # noqa: N802 (a constant made fresh)
    """The default rules, in the order they apply."""
    return [IntoOpening(), RestOnReference(), SupportFloor(), BoundCarry(), ClearObstacles(),
            FitAmongWalls(), StraightDescent(), FinalLift()]


def adjust_goal(rules: list[PlacementRule], S: np.ndarray, G: np.ndarray,
                context: PlacementContext) -> np.ndarray:
    """G after every rule's goal hook, in order."""
    for rule in rules:
        G = rule.adjust_goal(S, G, context)
    return G


def adjust_carry(rules: list[PlacementRule], carry: Carry, context: PlacementContext) -> Carry:
    """The carry after every rule's carry hook, in order."""
    for rule in rules:
        carry = rule.adjust_carry(carry, context)
    return carry
