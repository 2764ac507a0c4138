# The station every task's scenario extends (``base: station_base.yaml``): a
# Franka Panda welded on a table, its joint impedance gains and home pose, a
# RealSense-D435-like RGB-D camera facing the robot, and the visualization.
# World frame W: table top is z = 0, robot base at the origin, +x forward.
# A task's file adds its free objects (directives after these) and ``objects``.
plant_config:
  time_step: 0.005
  contact_model: hydroelastic_with_fallback
  discrete_contact_approximation: sap
directives:
- add_model:
    name: table
    file: package://orion_drake_models/table/table.sdf
- add_weld:
    parent: world
    child: table::table_top
- add_model:
    name: panda
    file: package://orion_drake_models/panda/panda.urdf
- add_weld:
    parent: table::table_top
    child: panda::panda_link0
panda:
  model: panda
  kp: [100, 100, 100, 100, 75, 150, 50]
  kd: [20, 20, 20, 20, 7.5, 15, 5]
  q_home: [0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398]
  hand: {kp: 2000.0, kd: 40.0, force_limit: 40.0}
cameras:
  camera0:
    name: camera0
    width: 640
    height: 480
    # RealSense D435 colour stream at 640x480: fx = fy ~ 615 px.
    focal: !FocalLength {x: 615.0, y: 615.0}
    renderer_name: vtk
    renderer_class: RenderEngineVtk
    background: {rgba: [0.78, 0.80, 0.84, 1.0]}
    clipping_near: 0.05
    clipping_far: 5.0
    z_near: 0.1
    z_far: 3.0
    X_PB:
      base_frame: world
      translation: [1.2, 0.2, 0.65]
      rotation: !Rpy {deg: [-125.32, 0.0, 104.93]}  # looks at (0.45, 0, 0.1)
    rgb: true
    depth: true
    label: true
    fps: 30.0
visualization:
  publish_period: 0.02
  publish_proximity: false
  publish_inertia: false
  publish_contacts: false
