"""Registration of partial views: an object seen from opposite sides by the
demo camera and the robot camera (rendered here by a z-buffer, no simulator)."""

import dataclasses as dc

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from orion_drake.policy.registration import register, yaw_of
from orion_drake.policy.scene import SceneObservation

K = np.array([[600.0, 0.0, 320.0], [0.0, 600.0, 240.0], [0.0, 0.0, 1.0]])
SIZE = (640, 480)


def _boat_surface(step: float = 0.002) -> np.ndarray:
    """Points (m) on a boat-like solid in its frame: a hull box x in [-0.12,
    0.06], |y| <= 0.06, z in [0, 0.04], and a bow tapering to x = 0.12."""
    pts = []
    for x in np.arange(-0.12, 0.12, step):
        half = 0.06 if x <= 0.06 else 0.06 * (0.12 - x) / 0.06
        ys = np.arange(-half, half, step)
        pts += [(x, y, 0.04) for y in ys]                      # deck
        for y in (-half, half):
            pts += [(x, y, z) for z in np.arange(0.0, 0.04, step)]  # sides
    for y in np.arange(-0.06, 0.06, step):
        pts += [(-0.12, y, z) for z in np.arange(0.0, 0.04, step)]  # stern
    return np.array(pts)


def _camera(p_WC, target) -> RigidTransform:
    """A camera at p_WC looking at target (z forward, y down)."""
    z = np.asarray(target, float) - p_WC
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return RigidTransform(RotationMatrix(np.column_stack([x, y, z])), p_WC)


def _render(points_W: np.ndarray, X_WC: RigidTransform):
    """The points the camera sees (nearest per pixel) and its depth image,
    the table (z = 0) behind them."""
    W, H = SIZE
    vv, uu = np.mgrid[0:H, 0:W]
    rays_C = np.stack([(uu - K[0, 2]) / K[0, 0], (vv - K[1, 2]) / K[1, 1], np.ones((H, W))], -1)
    R, p = X_WC.rotation().matrix(), X_WC.translation()
    rays_W = rays_C @ R.T
    depth = -p[2] / rays_W[..., 2]                       # the table plane, along z_C
    p_C = X_WC.inverse().multiply(points_W.T).T
    u = np.round(K[0, 0] * p_C[:, 0] / p_C[:, 2] + K[0, 2]).astype(int)
    v = np.round(K[1, 1] * p_C[:, 1] / p_C[:, 2] + K[1, 2]).astype(int)
    # Each surface point covers a few pixels (the surface has no holes).
    for du in (-1, 0, 1):
        for dv in (-1, 0, 1):
            uu_, vv_ = u + du, v + dv
            ok = (uu_ >= 0) & (uu_ < W) & (vv_ >= 0) & (vv_ < H)
            np.minimum.at(depth, (vv_[ok], uu_[ok]), p_C[ok, 2])
    inside = (u >= 0) & (u < W) & (v >= 0) & (v < H)
    seen = np.nonzero(inside)[0]
    seen = seen[p_C[seen, 2] <= depth[v[seen], u[seen]] + 0.005]
    return points_W[seen], depth.astype(np.float32)


def _boat_views():
    boat = _boat_surface()
    X_WDemo = RigidTransform(RollPitchYaw(0, 0, 0.3), [0.0, 0.0, 0.0])
    demo_camera = np.array([0.05, -0.55, 0.45])
    demo_points, _ = _render(X_WDemo.multiply(boat.T).T, _camera(demo_camera, [0, 0, 0]))
    X_WRobot = RigidTransform(RollPitchYaw(0, 0, 2.0), [0.55, 0.05, 0.0])
    robot_camera = np.array([0.5, 0.6, 0.45])
    X_WC = _camera(robot_camera, [0.55, 0.05, 0.0])
    observed, depth = _render(X_WRobot.multiply(boat.T).T, X_WC)
    scene = SceneObservation(None, [], {}, [], depth=depth, K=K, X_WC=X_WC)
    X_true = X_WRobot.multiply(X_WDemo.inverse())
    return demo_points, observed, scene, X_true


@pytest.fixture(scope="module")
def opposite_views():
    return _boat_views()


def _errors(X: RigidTransform, X_true: RigidTransform, points: np.ndarray):
    d = np.linalg.norm(X.multiply(points.T) - X_true.multiply(points.T), axis=0)
    dyaw = np.degrees(np.angle(np.exp(1j * (yaw_of(X) - yaw_of(X_true)))))
    return float(d.mean()), abs(float(dyaw))


def test_free_space_resolves_an_end_for_end_flip(opposite_views):
    demo_points, observed, scene, X_true = opposite_views
    r = register(demo_points, observed, None, lambda p: scene.seen_free(p, 0.01, 3))
    error, dyaw = _errors(r.X, X_true, demo_points)
    assert error < 0.01 and dyaw < 5.0, (error, dyaw, r.method, r.fitness, r.free)
    assert r.free < 0.02
    # The flipped pose overlaps the seen sides at least as well, but puts demo
    # points where the robot camera sees through: it is charged for them.
    flipped = [h for h in r.hypotheses if _errors(h.X, X_true, demo_points)[1] > 150]
    assert flipped and all(h.free > 0.03 and h.score < r.score for h in flipped)




def _juice_box_surface(step: float = 0.002) -> np.ndarray:
    """Points (m) on a juice box in its frame: 6.5 x 4.5 x 11 cm, and its
    spout, a 1.2 cm radius cylinder 2 cm tall on top at x = +0.02."""
    lx, ly, lz = 0.065, 0.045, 0.11
    xs, ys, zs = (np.arange(-a / 2, a / 2 + 1e-9, step) for a in (lx, ly, lz))
    zs = zs + lz / 2
    pts = [(x, y, lz) for x in xs for y in ys]
    pts += [(x, s * ly / 2, z) for x in xs for z in zs for s in (-1, 1)]
    pts += [(s * lx / 2, y, z) for y in ys for z in zs for s in (-1, 1)]
    for a in np.arange(0, 2 * np.pi, step / 0.012):
        pts += [(0.02 + 0.012 * np.cos(a), 0.012 * np.sin(a), lz + z)
                for z in np.arange(0, 0.02, step)]
    pts += [(0.02 + r * np.cos(a), r * np.sin(a), lz + 0.02)
            for r in np.arange(0, 0.012, step) for a in np.arange(0, 2 * np.pi, step / 0.012)]
    return np.array(pts)


def test_a_box_seen_from_opposite_faces_is_not_half_turned():
    """The demo camera sees one long face and the top, the robot's the other
    long face and the top: overlap alone lays the faces on each other, the
    box a half turn off (its spout at the wrong end). Judged on what both
    cameras could have seen, the registration finds the true pose."""
    box = _juice_box_surface()
    X_WDemo = RigidTransform(RollPitchYaw(0, 0, 0.0), [0.0, 0.0, 0.0])
    demo_camera = np.array([0.1, -0.5, 0.45])
    demo_points, _ = _render(X_WDemo.multiply(box.T).T, _camera(demo_camera, [0, 0, 0.05]))
    X_WRobot = RigidTransform(RollPitchYaw(0, 0, 0.4), [0.5, 0.0, 0.0])
    X_WC = _camera(np.array([0.55, 0.55, 0.45]), [0.5, 0.0, 0.05])
    observed, depth = _render(X_WRobot.multiply(box.T).T, X_WC)
    scene = SceneObservation(None, [], {}, [], depth=depth, K=K, X_WC=X_WC)
    X_true = X_WRobot.multiply(X_WDemo.inverse())
    free = lambda p: scene.seen_free(p, 0.01, 3)  # noqa: E731
    plain = register(demo_points, observed, None, free)
    assert _errors(plain.X, X_true, demo_points)[1] > 150  # The half turn.
    r = register(demo_points, observed, None, free, (demo_camera, X_WC.translation()))
    error, dyaw = _errors(r.X, X_true, demo_points)
    assert error < 0.01 and dyaw < 20.0, (error, dyaw, r.method)


def test_a_half_turn_that_empties_seen_free_space_needs_no_margin():
    """The boat seen from its two sides (complex boat, outdoor demo, all axes,
    seed 2): end for end it overlaps better (0.86 vs 0.63) but puts 5.4 % of
    the demo points where the robot camera sees through. A half turn that
    puts none there and whose visible overlap is as high replaces it, though
    not by ``visible_margin``; with a smaller free-space difference it still
    needs the margin."""
    from orion_drake.policy.registration import Hypothesis, RegistrationConfig, _visible_turn

    config = RegistrationConfig()
    turned = RigidTransform(RotationMatrix.MakeZRotation(np.pi), [0.0, 0.0, 0.0])
    best = Hypothesis(RigidTransform(), 0.855, 0.003, "free_space_search", 0.054,
                      0.855 - 4 * 0.054, 0.855)
    other = Hypothesis(turned, 0.626, 0.003, "free_space_search", 0.0, 0.626, 0.677)
    assert _visible_turn([best, other], [best, other], config) is other
    # The same overlaps, 3 % of the points in free space: not decisive.
    weaker = Hypothesis(RigidTransform(), 0.855, 0.003, "free_space_search", 0.03,
                        0.855 - 4 * 0.03, 0.80)
    assert _visible_turn([weaker, other], [weaker, other], config) is None
    assert _visible_turn([best, other], [best, other],
                         dc.replace(config, visible_free_decisive=1.0)) is None


def test_a_quarter_turn_on_what_both_cameras_saw_replaces_the_best():
    """A novel juice box, its long face laid onto the demo's short one (pour
    juice seed 2, all axes): the best overlap (0.69) puts 3.7 % of the demo
    in seen free space; refined on what both cameras could see, a pose a
    quarter turn (87 deg) from it puts none there and sees 0.94 of it."""
    from orion_drake.policy.registration import Hypothesis, RegistrationConfig, _visible_turn

    config = RegistrationConfig()
    best = Hypothesis(RigidTransform(RotationMatrix.MakeZRotation(np.radians(116.5))), 0.690,
                      0.003, "free_space_search", 0.037, 0.690 - 4 * 0.037, 0.698)
    quarter = Hypothesis(RigidTransform(RotationMatrix.MakeZRotation(np.radians(-156.3))), 0.622,
                         0.003, "yaw_sweep_visible", 0.0, 0.622, 0.937)
    assert _visible_turn([best], [best, quarter], config) is quarter
    assert _visible_turn([best], [best, quarter], dc.replace(config, visible_turn_deg=90.0)) is None
    # The boat end for end (complex boat seed 5, outdoor demo): 1.5 % in free
    # space against none, its visible overlap 0.09 lower.
    end_for_end = Hypothesis(RigidTransform(RotationMatrix.MakeZRotation(np.radians(172.8))),
                             0.796, 0.003, "free_space_search", 0.015, 0.796 - 4 * 0.015, 0.833)
    upright = Hypothesis(RigidTransform(RotationMatrix.MakeZRotation(np.radians(-6.3))), 0.525,
                         0.003, "yaw_sweep_visible", 0.0, 0.525, 0.862)
    assert _visible_turn([end_for_end], [end_for_end, upright], config) is upright
    assert _visible_turn([end_for_end], [end_for_end, upright],
                         dc.replace(config, visible_free_margin=0.02)) is None
    # A slide of a few degrees is the ranking's business, not this rule's.
    near = dc.replace(quarter, X=RigidTransform(RotationMatrix.MakeZRotation(np.radians(146.5))))
    assert _visible_turn([best], [best, near], config) is None


def test_the_peak_is_a_small_raised_feature_not_a_broad_top():
    from orion_drake.policy.registration import RegistrationConfig, peak_point

    config = RegistrationConfig()
    box = _juice_box_surface()
    X_WC = _camera(np.array([0.1, -0.5, 0.45]), [0, 0, 0.05])
    seen, _ = _render(box, X_WC)
    peak = peak_point(seen, config)
    assert peak is not None and np.linalg.norm(peak[:2] - [0.02, 0.0]) < 0.006, peak
    no_spout = box[box[:, 2] <= 0.11 + 1e-9]
    assert peak_point(_render(no_spout, X_WC)[0], config) is None  # the top face is broad
    a = np.linspace(0, 2 * np.pi, 400)
    rim = np.c_[0.04 * np.cos(a), 0.04 * np.sin(a), np.full_like(a, 0.09)]
    assert peak_point(np.vstack([no_spout, rim]), config) is None  # a mug's rim


def test_the_hypothesis_that_lays_the_spout_where_it_is_seen_wins():
    """A novel juice box (pour juice seed 200000, all axes, outdoor demo):
    the best by the ranking is a quarter turn off, its spout still near the
    observed one; the half-turned poses overlap best (0.88) with the spout
    4 cm off. The pose that lays the spout where it is seen and explains what
    both cameras saw best (0.93, none of the demo in seen free space) wins;
    with no peak on the box, the ranking stands."""
    from orion_drake.policy.registration import Hypothesis, RegistrationConfig, _peak_choice

    config = RegistrationConfig()
    box = _juice_box_surface()
    demo_points, _ = _render(box, _camera(np.array([0.1, -0.5, 0.45]), [0, 0, 0.05]))
    X_WRobot = RigidTransform(RollPitchYaw(0, 0, -0.6), [0.5, 0.0, 0.0])
    observed, _ = _render(X_WRobot.multiply(box.T).T,
                          _camera(np.array([0.55, 0.55, 0.45]), [0.5, 0.0, 0.05]))

    def about_centre(yaw):  # X_WRobot, turned about the box's vertical axis by yaw
        return X_WRobot @ RigidTransform(RotationMatrix.MakeZRotation(yaw), [0.0, 0.0, 0.0])

    quarter = Hypothesis(about_centre(np.pi / 2) @ RigidTransform([0.0, 0.04, 0.0]), 0.614,
                         0.003, "free_space_search", 0.007, 0.614 - 4 * 0.007, 0.832)
    half = Hypothesis(about_centre(np.pi), 0.882, 0.003, "yaw_sweep", 0.088,
                      0.882 - 4 * 0.088, 0.882)
    true = Hypothesis(X_WRobot, 0.367, 0.003, "yaw_sweep_visible", 0.0, 0.367, 0.931)
    chosen, laid = _peak_choice(quarter, [quarter, half, true], demo_points, observed, config)
    assert chosen is true and half not in laid
    assert _peak_choice(true, [quarter, half, true], demo_points, observed, config) is None
    flat = demo_points[demo_points[:, 2] <= 0.11 + 1e-9]
    assert _peak_choice(quarter, [quarter, half, true], flat, observed, config) is None
    assert _peak_choice(quarter, [quarter, half, true], demo_points, observed,
                        dc.replace(config, peak=False)) is None


def test_a_plain_box_scores_less_than_the_box_with_the_spout_in_correspondence():
    """A distractor box of the juice box's size (pour juice seed 200005, all
    axes): registration lays the demo box on it about as well; without the
    spout the demo box has, it scores ``peakless_charge`` less."""
    from orion_drake.oog import ObjectNode
    from orion_drake.policy.registration import RegistrationConfig
    from orion_drake.policy.scene import ObservedObject, registration_fit

    config = RegistrationConfig()
    box = _juice_box_surface()
    demo_points, _ = _render(box, _camera(np.array([0.1, -0.5, 0.45]), [0, 0, 0.05]))
    node = ObjectNode("o0", demo_points, np.zeros_like(demo_points), "box")
    X_WC = _camera(np.array([0.55, 0.55, 0.45]), [0.5, 0.0, 0.05])
    at = RigidTransform(RollPitchYaw(0, 0, 0.4), [0.5, 0.0, 0.0])
    spouted, _ = _render(at.multiply(box.T).T, X_WC)
    plain, _ = _render(at.multiply(box[box[:, 2] <= 0.11 + 1e-9].T).T, X_WC)

    def score(points, cfg):
        return registration_fit(cfg)(node, ObservedObject(points, np.zeros_like(points), None))

    with_spout, without = score(spouted, config), score(plain, config)
    assert with_spout > without + config.peakless_charge - 0.1, (with_spout, without)
    uncharged = score(plain, dc.replace(config, peakless_charge=0.0))
    assert abs(uncharged - without - config.peakless_charge) < 1e-9


def _mug_surface(step: float = 0.002, handle: bool = True) -> np.ndarray:
    """Points (m) on a mug in its frame: a cylinder of radius 3.3 cm and height
    9 cm standing on z = 0, with a handle, a half ring of 2 cm radius (a 4 mm
    tube) in the x-z plane beside it at +x; without the handle, a cylinder."""
    a = np.arange(0.0, 2 * np.pi, step / 0.033)
    pts = [np.c_[0.033 * np.cos(a), 0.033 * np.sin(a), np.full_like(a, z)]
           for z in np.arange(0.0, 0.09, step)]
    if handle:
        for t in np.linspace(-np.pi / 2, np.pi / 2, 40):      # along the ring
            for s in np.linspace(0.0, 2 * np.pi, 12, endpoint=False):  # around the tube
                r = 0.02 + 0.004 * np.cos(s)
                pts.append(np.array([[0.033 + r * np.cos(t), 0.004 * np.sin(s),
                                      0.047 + r * np.sin(t)]]))
    return np.vstack(pts)


def test_the_handle_is_a_part_to_one_side_of_a_round_body():
    from orion_drake.policy.registration import RegistrationConfig, handle_point

    config = RegistrationConfig()
    X_WC = _camera(np.array([0.2, -0.5, 0.4]), [0, 0, 0.05])   # sees the handle side-on
    seen, _ = _render(_mug_surface(), X_WC)
    handle = handle_point(seen, config)
    assert handle is not None and 0.045 < handle[0] < 0.06 and abs(handle[1]) < 0.01, handle
    assert handle_point(_render(_mug_surface(handle=False), X_WC)[0], config) is None
    behind = _camera(np.array([-0.5, 0.05, 0.4]), [0, 0, 0.05])  # the body hides it
    assert handle_point(_render(_mug_surface(), behind)[0], config) is None
    box = _juice_box_surface()          # a box's corners lie on all sides of a circle
    assert handle_point(_render(box[box[:, 2] <= 0.11 + 1e-9], X_WC)[0], config) is None


def test_a_cylinder_scores_less_than_the_mug_with_its_handle_in_correspondence():
    """A cylinder distractor of the mug's size (mug on coaster seed 600003,
    all axes): without the handle the demo mug has, it scores
    ``handleless_charge`` less; a demo mug whose handle was out of view
    charges nothing."""
    from orion_drake.oog import ObjectNode
    from orion_drake.policy.registration import RegistrationConfig
    from orion_drake.policy.scene import ObservedObject, registration_fit

    config = RegistrationConfig()
    demo_points, _ = _render(_mug_surface(), _camera(np.array([0.2, -0.5, 0.4]), [0, 0, 0.05]))
    node = ObjectNode("o0", demo_points, np.zeros_like(demo_points), "mug")
    X_WC = _camera(np.array([0.6, 0.55, 0.45]), [0.5, 0.0, 0.05])
    at = RigidTransform(RollPitchYaw(0, 0, 1.2), [0.5, 0.0, 0.0])
    mug, _ = _render(at.multiply(_mug_surface().T).T, X_WC)
    cylinder, _ = _render(at.multiply(_mug_surface(handle=False).T).T, X_WC)

    def score(points, cfg, demo=node):
        return registration_fit(cfg)(demo, ObservedObject(points, np.zeros_like(points), None))

    assert score(mug, config) > score(cylinder, config) + config.handleless_charge - 0.1
    uncharged = score(cylinder, dc.replace(config, handleless_charge=0.0))
    assert abs(uncharged - score(cylinder, config) - config.handleless_charge) < 1e-9
    hidden = _render(_mug_surface(), _camera(np.array([-0.5, 0.05, 0.4]), [0, 0, 0.05]))[0]
    plain_demo = ObjectNode("o0", hidden, np.zeros_like(hidden), "mug")
    assert score(cylinder, config, plain_demo) == score(cylinder, dc.replace(
        config, handleless_charge=0.0), plain_demo)


def test_a_box_scores_less_than_a_can_for_the_demo_can_in_correspondence():
    """A box distractor of the can's height (peas_on_plate seed 600017, all
    axes) whose colour was nearer the demo can's than the novel can's: the
    demo can is round, the box clearly not, so it scores ``unround_charge``
    less. Small boxes (any circle fits them within the tolerance), one face
    of a box (a short arc of a wide circle) and mugs with their handle in
    view are not taken for round or unround."""
    from orion_drake.oog import ObjectNode
    from orion_drake.policy.registration import RegistrationConfig, is_round, is_unround
    from orion_drake.policy.scene import ObservedObject, registration_fit

    config = RegistrationConfig()
    can = _mug_surface(handle=False)
    demo_points, _ = _render(can, _camera(np.array([0.2, -0.5, 0.4]), [0, 0, 0.05]))
    node = ObjectNode("o0", demo_points, np.zeros_like(demo_points), "can")
    assert is_round(demo_points, config)
    X_WC = _camera(np.array([0.6, 0.55, 0.45]), [0.5, 0.0, 0.05])
    at = RigidTransform(RollPitchYaw(0, 0, 0.5), [0.5, 0.0, 0.0])
    box = _juice_box_surface()
    box = box[box[:, 2] <= 0.11 + 1e-9] * [1.3, 1.3, 0.85]        # 5.2 x 7.8 x 9.4 cm
    seen_can, _ = _render(at.multiply(can.T).T, X_WC)
    seen_box, _ = _render(at.multiply(box.T).T, X_WC)
    assert is_unround(seen_box, config) and not is_unround(seen_can, config)

    def score(points, cfg):
        return registration_fit(cfg)(node, ObservedObject(points, np.zeros_like(points), None))

    charged, uncharged = score(seen_box, config), score(seen_box, dc.replace(config, unround_charge=0.0))
    assert abs(uncharged - charged - config.unround_charge) < 1e-9
    assert score(seen_can, config) == score(seen_can, dc.replace(config, unround_charge=0.0))
    cube = _juice_box_surface()
    cube = cube[cube[:, 2] <= 0.11 + 1e-9] * [0.7, 0.7, 0.3]        # 2.8 x 2.8 cm: small
    assert not is_round(_render(cube, _camera(np.array([0.2, -0.5, 0.4]), [0, 0, 0.02]))[0], config)
    face_on = _render(box, _camera(np.array([0.0, -0.6, 0.2]), [0, 0, 0.05]))[0]
    assert not is_round(face_on, config)
    mug = _render(at.multiply(_mug_surface().T).T, X_WC)[0]
    assert not is_unround(mug, config)
