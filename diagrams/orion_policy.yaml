# The ORION policy's settings (orion_drake.policy.config.OrionPolicyConfig),
# one block per stage of Algorithm 2. These are the defaults; a file given to
# `run --policy-config` or `evaluate --policy-config` need only name what it
# changes. Lengths m, angles deg (rad where the name says so), speeds m/s,
# times s. What each setting means: the dataclass docstrings; why a default
# has its value: docs/tuning.md.
#
# placement.rules is an ordered list: each rule adjusts the goal keypoints,
# then the carry's tool poses, in this order (orion_drake.policy.placement).
perception:
  robot_radius: 0.085
  robot_base_radius: 0.13
  voxel: 0.004
  min_object_pixels: 20
  grip_closed_width: 0.075
  elevated: 0.02
  rest_footprint: 0.02
  min_split_points: 40
  oversplit_cost: 0.5
  min_chroma_separation: 0.05
  min_part_height: 0.015
  min_part_offset: 0.02
  support_split_levels: [0.5, 0.7]
  split_gain: 0.2
  fragment_lift: 0.01
  fragment_distance: 0.02
  fragment_fraction: 0.3
  fragment_top_margin: 0.005
  min_object_height: 0.004
  filter_above_noise: 0.001
  filter_size_px: 5
  noise_height_factor: 3.0
  replane_tilt_deg: 0.3
  replane_height: 0.002
  self_calibration: true
  self_calibration_min_points: 300
  self_calibration_edge_jump: 0.015
  self_calibration_distances: [0.05, 0.02, 0.01]
  self_calibration_min_fitness: 0.6
  self_calibration_min_gain: 0.1
  self_calibration_min_shift: 0.006
  self_calibration_noise_factor: 3.0
correspondence:
  max_shape_cost: 1.2
  colour_weight: 3.0
  colour_cap: 0.2
  by_registration: true
  contest_margin: 0.6
  registration_weight: 1.5
  memory_weight: 2.0
  memory_distance: 0.1
  ungraspable_cost: 2.0
registration:
  free_space: true
  visibility: true
  voxel: 0.004
  normal_radius: 0.012
  feature_radius: 0.025
  ransac_distance: 0.008
  ransac_iterations: 50000
  ransac_confidence: 0.999
  icp_distance: 0.008
  icp_iterations: 40
  yaw_hypotheses: 12
  min_fitness: 0.35
  retries: 2
  max_tilt_deg: 20.0
  seed: 0
  free_weight: 4.0
  free_margin: 0.01
  free_erode_px: 3
  search_yaws: 24
  search_offset: 0.03
  search_step: 0.015
  search_starts: 6
  search_points: 400
  min_visible: 0.12
  visible_margin: 0.05
  visible_turn_deg: 60.0
  visible_free_margin: 0.01
  visible_free_decisive: 0.04
  peak: true
  peak_depth: 0.01
  peak_max_radius: 0.02
  peak_min_points: 8
  peak_distance: 0.015
  peakless_charge: 0.5
  section_band: [0.3, 0.8]
  section_tolerance: 0.006
  handle: true
  handle_round: 0.6
  handle_clearance: 0.006
  handle_fraction: [0.08, 0.4]
  handle_spread_deg: 25.0
  handle_reach: 0.5
  handleless_charge: 0.5
  round: true
  round_demo: 0.95
  round_min_radius: 0.025
  round_min_span_deg: 100.0
  round_observed: 0.9
  unround_charge: 0.5
warping:
  rotation: true
  min_travel: 0.01
  symmetric_tolerance: 0.01
  symmetric_shift: 0.015
  relief_symmetry: true
  relief_height: 0.005
  relief_distance: 0.004
  relief_tolerance: 0.05
  registration_memory: true
  memory_tolerance: 0.05
  max_noise_tilt_deg: 28.0
  hidden_keypoint_weight: 0.1
  task_frame_min_separation: 0.02
  observed_keypoints: 40
  inside_depth: 0.02
placement:
  rules:
  - !IntoOpening
    search: 0.15
    clearance: 0.003
    floor_height: 0.012
    wall_band: 0.03
    min_wall_sides: 3
    grid_step: 0.003
  - !RestOnReference
    max_tilt_deg: 28.0
    support_tolerance: 0.01
    footprint: 0.01
    core: 0.5
  - !SupportFloor {}
  - !BoundCarry
    max_detour: 0.15
    max_rise: 0.30
  - !ClearObstacles
    clearance: 0.02
    max_lift: 0.15
    footprint: 0.015
    reference_margin: 0.02
    reference_rise: 0.01
  - !FitAmongWalls
    wall_height: 0.007
    search: 0.02
    clearance: 0.004
    grid_step: 0.002
  - !StraightDescent
    insertion_depth: 0.006
    insertion_clearance: 0.015
    insertion_band: 0.02
    always: 0.0
    coarse: 0.04
    settle_s: 0.5
    speed: 0.06
  - !FinalLift
    height: 0.002
motion:
  grasp:
    min_depth: 0.03
    max_depth: 0.05
    jaw_clearance: 0.003
    finger_half_width: 0.012
    yaw_samples: 24
    narrowest: true
    narrowest_tolerance: 0.005
    max_opening: 0.08
    flat_top_depth: 0.006
    flat_top_cover: 0.5
    square_top_fill: 0.9
    cylinder_top_ratio: 0.75
    cylinder_inliers: 0.6
    hidden_tolerance: 0.15
  watch:
    enabled: true
    tolerance: 0.015
    noise_factor: 3.0
    moved_share: 0.25
    min_pixels: 30
    erode_px: 2
    max_pixels: 400
  approach_height: 0.12
  approach_speed: 0.25
  grasp_speed: 0.06
  carry_speed: 0.1
  retreat_speed: 0.1
  waypoint_spacing: 0.01
  waypoint_angle: 0.1
  free_space_step: 0.03
  max_joint_step: 0.2
  pour_turns_deg: [30.0, -30.0, 60.0, -60.0, 90.0, -90.0]
  round_fraction: 0.8
seed: 0
