# Station for the mug_on_coaster task: a Franka Panda on a table, a mug and a
# coaster (free bodies; their poses are sampled per episode by the task), and a
# RealSense-D435-like RGB-D camera facing the robot. World frame W: table top
# is z = 0, robot base at the origin, +x forward.
base: station_base.yaml
directives:
- add_model:
    name: mug
    file: package://orion_drake_models/mug/mug.sdf
- add_model:
    name: coaster
    file: package://orion_drake_models/coaster/coaster.sdf
objects: [mug, coaster]
