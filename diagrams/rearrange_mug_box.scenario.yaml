# Station for the rearrange_mug_box task: a Franka Panda on a table, a mug, a
# coaster, a cream cheese box and a divided plate (free bodies; their poses are
# sampled per episode by the task), and a RealSense-D435-like RGB-D camera
# facing the robot. World frame W: table top is z = 0, robot base at the origin,
# +x forward.
base: station_base.yaml
directives:
- add_model:
    name: mug
    file: package://orion_drake_models/mug/mug.sdf
- add_model:
    name: coaster
    file: package://orion_drake_models/coaster/coaster.sdf
- add_model:
    name: cheese_box
    file: package://orion_drake_models/cheese/cheese.sdf
- add_model:
    name: plate
    file: package://orion_drake_models/plate/plate.sdf
objects: [mug, coaster, cheese_box, plate]
