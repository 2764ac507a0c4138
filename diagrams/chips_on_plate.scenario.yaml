# Station for the chips_on_plate task: a Franka Panda on a table,
# a bag of chips and a plain round plate (free bodies; their poses are sampled per
# episode by the task), and a RealSense-D435-like RGB-D camera facing the robot.
# World frame W: table top is z = 0, robot base at the origin, +x forward.
base: station_base.yaml
directives:
- add_model:
    name: chips_bag
    file: package://orion_drake_models/chips_bag/chips_bag.sdf
- add_model:
    name: round_plate
    file: package://orion_drake_models/round_plate/round_plate.sdf
objects: [chips_bag, round_plate]
