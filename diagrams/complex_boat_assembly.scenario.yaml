# Station for the complex_boat_assembly task: a Franka Panda on a table, a chimney part,
# a red toy block and a toy boat with two deck slots (free bodies; their poses are sampled per episode by the task), and a
# RealSense-D435-like RGB-D camera facing the robot. World frame W: table top
# is z = 0, robot base at the origin, +x forward.
base: station_base.yaml
directives:
- add_model:
    name: chimney
    file: package://orion_drake_models/chimney/chimney.sdf
- add_model:
    name: toy_block
    file: package://orion_drake_models/toy_block/toy_block.sdf
- add_model:
    name: boat
    file: package://orion_drake_models/boat/boat.sdf
objects: [chimney, toy_block, boat]
