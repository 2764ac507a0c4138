"""The ORION policy's settings, one dataclass per stage of Algorithm 2.

``OrionPolicyConfig`` holds them all and is what ``MakeOrionPolicy`` takes. It
loads from YAML with Drake's ``yaml_load_typed`` (``load_policy_config``); the
defaults ship as ``diagrams/orion_policy.yaml``, and a file need only name what
it changes::

    placement:
      rules:
      - !RestOnReference {}
      - !SupportFloor {}
      - !FinalLift {height: 0.004}
    motion: {carry_speed: 0.08}

Each field says what it means and its unit. Why a default has the value it has
(the trials it mended, the command that shows it) is in ``docs/tuning.md``.
Lengths are in m, angles in deg unless a name says rad, speeds in m/s, times
in s.
"""


import dataclasses as dc
from pathlib import Path

from orion_drake.errors import OrionError
from orion_drake.policy.placement import DEFAULT_RULES, PlacementRule


@dc.dataclass
class PerceptionConfig:
    """The policy's perception front-end: self-filter, object clouds, grip,
    and the splitting of clusters that hold several objects."""

    robot_radius: float = 0.085
    """Depth pixels within this distance (m) of the robot's link chain are the robot's."""
    robot_base_radius: float = 0.13
    """... or within this distance (m, horizontal) of the base's vertical axis."""
    voxel: float = 0.004
    """Voxel size (m) of an observed object's cloud."""
    min_object_pixels: int = 20
    """A proposal with fewer depth pixels than this is dropped."""
    grip_closed_width: float = 0.075
    """A finger opening below this (m) counts as a closed grip."""
    elevated: float = 0.02
    """An object whose visible bottom is this high (m) stands on something."""
    rest_footprint: float = 0.02
    """What is within this (m, horizontal) of a cloud's footprint is under it."""
    min_split_points: int = 40
    """Each part of a split cluster has at least this many points."""
    oversplit_cost: float = 0.5
    """Cost of each part of a split beyond the plan's number of objects (a
    correspondence costs 0-2 an object)."""
    min_chroma_separation: float = 0.05
    """Two colours of one cluster this far apart in chromaticity are two objects."""
    min_part_height: float = 0.015
    """A part of a colour split raised off the table (``elevated``) and less
    tall than this (m) is a face of the object it tops (a lid), not an object."""
    min_part_offset: float = 0.02
    """The two parts of a colour split whose horizontal centres are nearer
    than this (m) and whose heights overlap are one object's colours."""
    support_overhang: float = 0.01
    """Points of a colour split's lower part this far (m) above its top and
    within this of the other part (horizontally) belong to the other part."""
    support_split_levels: list[float] = dc.field(default_factory=lambda: [0.5, 0.7])
    """Fractions of a cluster's height above which its points are taken for an
    object standing on the rest."""
    split_gain: float = 0.2
    """With as many objects in view as the plan has, a cluster is still split
    when its parts match two plan objects and lower the correspondence cost by this."""
    fragment_lift: float = 0.01
    """A cluster whose lowest points (2nd percentile) are this high (m) above
    the table does not stand on it; one that is also within ``fragment_distance``
    (m) of a cluster with at least 1 / ``fragment_fraction`` times its points,
    beside it (its centre outside that one's footprint) and not above its top,
    is a part of it seen apart (a mug's handle): ``policy.scene.attach_fragments``."""
    fragment_distance: float = 0.02
    """m."""
    fragment_fraction: float = 0.3
    """Points of the fragment over points of the cluster it joins, at most."""
    fragment_top_margin: float = 0.005
    """A fragment's top (98th percentile) is at most this (m) above that cluster's."""
    min_object_height: float = 0.004
    """What stands this high (m) over the table is an object's, at least."""
    filter_above_noise: float = 0.001
    """The depth image is median-filtered when the table's points scatter
    about their plane by more than this (robust standard deviation, m):
    ``policy.measured_view``."""
    filter_size_px: int = 5
    """Size of that median filter, px (3 or 5)."""
    noise_height_factor: float = 3.0
    """With a noisy camera, what stands this many times the table's (filtered)
    noise over it is an object's (when more than ``min_object_height``)."""
    replane_tilt_deg: float = 0.3
    """The table plane the camera measures replaces the calibrated one (z = 0)
    when their normals differ by more than this, deg ..."""
    replane_height: float = 0.002
    """... or their heights by more than this, m."""
    self_calibration: bool = True
    """Refine the camera's pose against the arm it sees (``policy.self_calibration``)."""
    self_calibration_min_points: int = 300
    """... given at least this many of the arm's depth points (every 2nd pixel) ..."""
    self_calibration_edge_jump: float = 0.015
    """... away from its silhouette (where the depth within 2 px spans more
    than this, m) ..."""
    self_calibration_distances: list[float] = dc.field(default_factory=lambda: [0.05, 0.02, 0.01])
    """... matched to its surface by ICP, coarse to fine: point-to-point within
    the first distance, then point-to-plane within each of the others, m ..."""
    self_calibration_min_fitness: float = 0.6
    """... when at least this share of them is within the last distance after it ..."""
    self_calibration_min_gain: float = 0.1
    """... and that share has grown by this much (an exact pose already
    explains nearly all of them) ..."""
    self_calibration_min_shift: float = 0.006
    """... and it moves a point of the workspace (the table within the arm's
    reach, ``self_calibration.WORKSPACE``) by more than this, m, ..."""
    self_calibration_noise_factor: float = 3.0
    """... plus this many times the table's depth noise (``measured_view``):
    the registration's own error grows with the noise."""


@dc.dataclass
class CorrespondenceConfig:
    """Which observed object stands for which plan object (the paper's VLM step)."""

    max_shape_cost: float = 1.2
    """Above this shape cost a pair is impossible (the cost is about 1 per
    factor e in height, 0.5 per factor e in width)."""
    colour_weight: float = 3.0
    """Cost per unit of chromaticity distance."""
    colour_cap: float = 0.2
    """Chromaticity distance counted at most (colour never vetoes a novel instance)."""
    by_registration: bool = True
    """Where several observed objects contest a plan object, the registration
    of its demo cloud onto each decides (False: descriptors alone)."""
    contest_margin: float = 0.6
    """Observed objects within this cost of a plan object's cheapest
    counterpart contest it."""
    registration_weight: float = 1.5
    """Cost of a contested pair per unit of registration score short of a perfect fit."""
    memory_weight: float = 2.0
    """Cost of an observed object ``memory_distance`` or more (m, horizontal)
    from where the policy last knew the plan object to be (linear below)."""
    memory_distance: float = 0.10
    ungraspable_cost: float = 2.0
    """Cost of a contested pair, for a plan object the plan grasps, whose
    observed object no top-down grasp of the gripper fits (0: not judged)."""


@dc.dataclass
class RegistrationConfig:
    """FPFH + RANSAC, yaw sweep and ICP of a demo cloud onto an observed one
    (``policy.registration``)."""

    free_space: bool = True
    """Charge hypotheses for demo points put where the robot camera sees
    free space (False: overlap alone, as the paper does)."""
    visibility: bool = True
    """Judge a turned hypothesis on what both cameras could have seen."""
    voxel: float = 0.004
    """Voxel size of the downsampled clouds, m."""
    normal_radius: float = 0.012
    """Radius (m) of the normal estimate."""
    feature_radius: float = 0.025
    """FPFH support radius, m."""
    ransac_distance: float = 0.008
    """RANSAC correspondence distance, m."""
    ransac_iterations: int = 50000
    ransac_confidence: float = 0.999
    icp_distance: float = 0.008
    """Correspondence distance of ICP and of the overlap score, m."""
    icp_iterations: int = 40
    yaw_hypotheses: int = 12
    """Yaws of the sweep that starts ICP besides RANSAC."""
    min_fitness: float = 0.35
    """Smallest symmetric overlap a registration must reach."""
    retries: int = 2
    """Further attempts with coarser voxels and another seed when it does not."""
    max_tilt_deg: float = 20.0
    """Hypotheses tilted more than this (deg) are not upright: dropped."""
    seed: int = 0
    free_weight: float = 4.0
    """Score charge per unit fraction of demo points put in seen free space."""
    free_margin: float = 0.01
    """A point is in free space when the seen depth lies this far beyond it
    (m) over ``free_erode_px`` pixels round it."""
    free_erode_px: int = 3
    search_yaws: int = 24
    """Yaws of the coarse free-space search."""
    search_offset: float = 0.03
    """Half-width of the square of centroid offsets the coarse search tries, m."""
    search_step: float = 0.015
    """Grid step of those offsets, and the distance within which the search
    counts a demo point as matched, m."""
    search_starts: int = 6
    """Best coarse-search candidates (one per yaw) refined by ICP."""
    search_points: int = 400
    """Demo points the coarse search scores each candidate with."""
    min_visible: float = 0.12
    """The overlap of the points each camera could have seen counts when at
    least this fraction of both clouds is left."""
    visible_margin: float = 0.05
    """A hypothesis turned by more than ``visible_turn_deg`` from the best
    replaces it when its visible overlap (less the free-space charge) is higher by this."""
    visible_turn_deg: float = 60.0
    """deg."""
    visible_free_margin: float = 0.01
    """... and only when the best puts at least this much more of the demo
    points in seen free space than it does."""
    visible_free_decisive: float = 0.04
    """When the best puts this much more there, the turned one needs no margin."""
    peak: bool = True
    """Lay a small raised feature (a juice box's spout) where it is seen: see
    ``policy.registration``."""
    peak_depth: float = 0.01
    """The peak: a cloud's points within this (m) of its top..."""
    peak_max_radius: float = 0.02
    """...when they lie within this (m) of their centre (90 % of them)..."""
    peak_min_points: int = 8
    """...and are at least this many."""
    peak_distance: float = 0.015
    """A hypothesis lays the demo's peak on the observed one within this, m (horizontally)."""
    peakless_charge: float = 0.5
    """Correspondence: an observed object without the demo object's peak
    scores this much less (``policy.scene.registration_fit``)."""
    section_band: list[float] = dc.field(default_factory=lambda: [0.3, 0.8])
    """The section of a cloud its shape cues look at (``handle``, ``round``):
    its points between these fractions of its height."""
    section_tolerance: float = 0.006
    """A section point within this (m) of the circle fitted to it lies on it."""
    handle: bool = True
    """Charge an observed object without the demo object's handle (a mug's):
    see ``policy.registration.handle_point``."""
    handle_round: float = 0.6
    """A handle's body is round: at least this fraction of the section on one circle..."""
    handle_clearance: float = 0.006
    """...and the handle is what lies farther than this (m) outside it..."""
    handle_fraction: list[float] = dc.field(default_factory=lambda: [0.08, 0.4])
    """...between these fractions of the section..."""
    handle_spread_deg: float = 25.0
    """...to one side: 90 % of it within this angle (deg) of its mean direction
    from the circle's centre (a box's corners lie on all sides)..."""
    handle_reach: float = 0.5
    """...reaching out at least this fraction of the radius beyond the circle
    (99th percentile; a box's corners reach 0.41)."""
    handleless_charge: float = 0.5
    """Correspondence: an observed object without the demo object's handle
    scores this much less (``policy.scene.registration_fit``)."""
    round: bool = True
    """Charge an observed object that is not round for a round demo object
    (a box for a can): see ``policy.registration.roundness``."""
    round_demo: float = 0.95
    """A demo object is round when at least this fraction of its section lies on one circle..."""
    round_min_radius: float = 0.025
    """...of at least this radius (m)..."""
    round_min_span_deg: float = 100.0
    """...and the section spans at least this angle round it (deg)."""
    round_observed: float = 0.9
    """An observed object is not round when less of its section than this
    lies on its circle and it has no handle."""
    unround_charge: float = 0.5
    """Correspondence: such an observed object scores this much less
    (``policy.scene.registration_fit``)."""


@dc.dataclass
class PatternHeadingConfig:
    """Settings of ``pattern_yaw``."""

    max_height: float = 0.03
    """Objects whose points span at most this height are flat, m."""
    inner_radius: float = 0.85
    """The part of the footprint (a fraction of its radius) whose pattern counts."""
    brightness_contrast: float = 0.35
    """A point whose brightness differs from the cloud's median by more than
    this fraction of it belongs to the pattern."""
    chroma_contrast: float = 0.06
    """Likewise a point whose chromaticity (r, g) is further than this from the median."""
    min_share: float = 0.02
    """The least share of the inner points the pattern must hold."""
    max_share: float = 0.4
    """The largest: more is a top of two colours, not a mark on it."""
    yaw_step_deg: float = 2.0
    """The sweep's step, deg."""
    max_distance: float = 0.12
    """The worst accepted fit: the patterns' symmetric mean nearest distance,
    as a fraction of the footprint's radius."""
    ambiguity_ratio: float = 1.5
    """Another yaw at least ``separation_deg`` away must fit this many times
    worse than the best."""
    separation_deg: float = 30.0
    """How far (deg) a yaw must be from the best to count as another."""


@dc.dataclass
class WarpingConfig:
    """Choosing among registrations, and Algorithms 3 and 4."""

    rotation: bool = True
    """Algorithm 4 before Algorithm 3 (False: translation warping only)."""
    min_travel: float = 0.01
    """Below this horizontal start-to-goal distance (m) the path is not turned."""
    symmetric_tolerance: float = 0.01
    """Registrations within this score of the best count as equally good; of
    those the pair (target, reference) that turns the target least wins."""
    symmetric_shift: float = 0.015
    """... if it puts the demo centroid within this (m) of where the best does."""
    relief_symmetry: bool = True
    """Of equally good registrations, only those that lay the demo cloud's
    relief on the observed cloud about as well as the best of them count."""
    relief_height: float = 0.005
    """The relief: demo points this far (m) above the cloud's median height."""
    relief_distance: float = 0.004
    """A relief point lies on the observed cloud within this (m)."""
    relief_tolerance: float = 0.05
    """Kept: within this of the best share of relief points laid on the cloud."""
    registration_memory: bool = True
    """A reference no step moves is registered with the policy's earlier
    registration of it as one more start, taken when within ``memory_tolerance``."""
    memory_tolerance: float = 0.05
    max_noise_tilt_deg: float = 28.0
    """A motion that does not end tilted by more than this (deg) is kept
    upright: its tilt is tracking noise. A larger one (a pour) is kept."""
    hidden_keypoint_weight: float = 0.1
    """Weight in eq. (1) of a keypoint in a frame where it was not seen."""
    task_frame_min_separation: float = 0.02
    """The RGB case (``pose-trajectory``): target and reference footprint
    centres closer than this (m) give the task frame no heading (it takes
    the table frame's x axis)."""
    observed_keypoints: int = 40
    """The RGB case: points of the observed target cloud that serve as its
    keypoints."""
    inside_depth: float = 0.02
    """A demo target whose bottom ends more than this (m) below its
    reference's top, over it, is set into it (``placement.IntoOpening``),
    from RGB-D and RGB-only plans alike."""
    contact_may_be_inside: bool = True
    """The RGB case: a demo target that ends in contact with its reference
    may have been set into it too (one view cannot tell a pot set on a vase
    from one set into it, its lower part hidden by the vase's front), so
    ``placement.IntoOpening`` looks for an opening in the robot's view of
    the reference (which keeps the goal where it finds none: a plate, a
    coaster)."""
    scale_by_reference: bool = True
    """The RGB case: the target's end offset from the reference's centre is
    scaled by the ratio of the reference's footprint as the robot sees it
    to the plan's (an RGB-only plan's scale is an estimate; the robot's
    view is metric: the reference's measured size fixes it)."""
    pattern_heading: PatternHeadingConfig = dc.field(default_factory=PatternHeadingConfig)
    """The RGB case: a flat reference's heading from the pattern on its top
    (``policy.pattern_heading``)."""


@dc.dataclass
class GraspConfig:
    """The top-down parallel-jaw grasp (``policy.grasping``)."""

    min_depth: float = 0.03
    """Tool point at least this far below the object's top, m."""
    max_depth: float = 0.05
    """... and at most this far, m."""
    jaw_clearance: float = 0.003
    """Free space kept between each finger and the object when open, m."""
    finger_half_width: float = 0.012
    """Half the finger pad width along x_G plus a margin, m."""
    yaw_samples: int = 24
    """Closing directions tried over a half turn."""
    narrowest: bool = True
    """A box (its top or seen section a rectangle) is grasped across its
    narrowest extent, on two opposite faces, not across its corners..."""
    narrowest_tolerance: float = 0.005
    """...any closing direction no more than this (m) wider than the narrowest."""
    max_opening: float = 0.08
    """The gripper's largest opening, m."""
    flat_top_depth: float = 0.006
    """Points this far below the top make up the object's top surface, m."""
    flat_top_cover: float = 0.5
    """A top covering this much of the footprint (rectangle areas) is flat."""
    square_top_fill: float = 0.9
    """A flat top filling this much of its smallest rectangle is a box's."""
    cylinder_top_ratio: float = 0.75
    """A circle whose radius exceeds the flat top's half side by more than 1 /
    this is no cylinder."""
    cylinder_inliers: float = 0.6
    """Fraction of the section within 3 mm of the fitted circle for a cylinder."""
    hidden_tolerance: float = 0.15
    """A finger path with more than this fraction out of sight is avoided
    when another is possible."""


@dc.dataclass
class PlacementConfig:
    """How the carry ends: an ordered list of rules (``policy.placement``),
    each applied to the goal keypoints and then to the carry's tool poses."""

    rules: list[PlacementRule] = dc.field(default_factory=lambda: list(DEFAULT_RULES()))


@dc.dataclass
class GraspWatchConfig:
    """The look at the target before the gripper descends to it
    (``policy.grasp_watch``): a step whose target has left its place is cut
    short, and the policy looks again (a push, a nudge)."""

    enabled: bool = True
    tolerance: float = 0.015
    """A watched pixel's depth may grow by this before it counts as gone, m ..."""
    noise_factor: float = 3.0
    """... or by this many times the measured depth noise, if more."""
    moved_share: float = 0.25
    """The target has gone when at least this share of its seen pixels see farther."""
    min_pixels: int = 30
    """Fewer watched (or now seen) pixels: no verdict, the step goes on."""
    erode_px: int = 2
    """The target's mask is eroded by this before its pixels are taken, px."""
    max_pixels: int = 400
    """At most this many pixels are watched."""


@dc.dataclass
class MotionConfig:
    """The step's joint plan: approach, grasp, carry, release, retreat."""

    grasp: GraspConfig = dc.field(default_factory=GraspConfig)
    watch: GraspWatchConfig = dc.field(default_factory=GraspWatchConfig)
    approach_height: float = 0.12
    """Pre-grasp and retreat height above the grasp / release pose, m."""
    approach_speed: float = 0.25
    """Tool speed to the pre-grasp pose, m/s."""
    grasp_speed: float = 0.06
    """Tool speed down to the grasp (and of a straight descent), m/s."""
    carry_speed: float = 0.10
    """Tool speed on the carry, m/s."""
    retreat_speed: float = 0.10
    """Tool speed up from the release, m/s."""
    waypoint_spacing: float = 0.01
    """Carry waypoints at least this far apart (m) ..."""
    waypoint_angle: float = 0.1
    """... or this far turned (rad)."""
    free_space_step: float = 0.03
    """IK every this many m on the approach and retreat, m."""
    max_joint_step: float = 0.2
    """Largest joint change between consecutive knots, rad."""
    pour_turns_deg: list[float] = dc.field(default_factory=lambda: [30.0, -30.0, 60.0, -60.0,
                                                                     90.0, -90.0])
    """A carry that ends still holding the target over a round reference (a
    bowl: see ``round_fraction``) and has no joint plan is tried again with its
    end turned about the reference's vertical axis by these angles, deg, in
    order (the target then pours from another side of it)."""
    round_fraction: float = 0.8
    """A round reference: at least this fraction of its points between 0.3 and
    0.8 of its height lie within 6 mm of one circle."""


@dc.dataclass
class OrionPolicyConfig:
    """All settings of the ORION policy, by stage."""

    perception: PerceptionConfig = dc.field(default_factory=PerceptionConfig)
    correspondence: CorrespondenceConfig = dc.field(default_factory=CorrespondenceConfig)
    registration: RegistrationConfig = dc.field(default_factory=RegistrationConfig)
    warping: WarpingConfig = dc.field(default_factory=WarpingConfig)
    placement: PlacementConfig = dc.field(default_factory=PlacementConfig)
    motion: MotionConfig = dc.field(default_factory=MotionConfig)
    seed: int = 0
    """Seed of the object proposer and the grasp's circle fit."""


DEFAULT_CONFIG_FILE = "orion_policy.yaml"
"""The shipped defaults, in ``diagrams/``."""


def load_policy_config(path: "str | Path | None" = None) -> OrionPolicyConfig:
    """The policy config in the YAML file ``path`` (settings it does not name
    keep their defaults); None: the defaults. Raises ``OrionError`` naming the
    file on a missing file, bad YAML, an unknown key or a wrong type."""
    import yaml
    from pydrake.common.yaml import yaml_load_typed

    if path is None:
        return OrionPolicyConfig()
    path = Path(path)
    if not path.is_file():
        raise OrionError(f"{path}: no such policy config file")
    try:
        config = yaml_load_typed(schema=OrionPolicyConfig, filename=str(path),
                                 defaults=OrionPolicyConfig())
    except (RuntimeError, ValueError, TypeError, KeyError, yaml.YAMLError, UnicodeDecodeError) as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise OrionError(f"{path}: {first}") from None
    _check_finite(config, str(path))
    if config.perception.filter_size_px not in (3, 5):
        raise OrionError(f"{path}: perception.filter_size_px: must be 3 or 5 (px), "
                         f"got {config.perception.filter_size_px}")
    return config


def _check_finite(value, where: str) -> None:
    """Every float setting of a config (dataclasses, lists) finite."""
    import math

    if isinstance(value, float) and not math.isfinite(value):
        raise OrionError(f"{where}: must be a finite number, got {value}")
    if dc.is_dataclass(value):
        for f in dc.fields(value):
            _check_finite(getattr(value, f.name), f"{where}: {f.name}" if ": " not in where
                          else f"{where}.{f.name}")
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _check_finite(v, f"{where}[{i}]")


def policy_config_to_yaml(config: OrionPolicyConfig) -> str:
    """``config`` as YAML text (every setting written out)."""
    from pydrake.common.yaml import yaml_dump_typed

    return yaml_dump_typed(config)


def policy_config_from_yaml(text: str) -> OrionPolicyConfig:
    """The policy config in YAML ``text`` (unnamed settings: the defaults)."""
    import yaml
    from pydrake.common.yaml import yaml_load_typed

    try:
        return yaml_load_typed(schema=OrionPolicyConfig, data=text, defaults=OrionPolicyConfig())
    except (RuntimeError, ValueError, TypeError, KeyError, yaml.YAMLError) as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise OrionError(f"policy config: {first}") from None


def shipped_policy_config_path() -> Path:
    """``diagrams/orion_policy.yaml`` as installed."""
    from orion_drake.resources import scenario_path

    return scenario_path(DEFAULT_CONFIG_FILE)

