# Station for the peas_on_plate task: a Franka Panda on a table, a can of peas and a
# divided plate (free bodies; their poses are sampled per episode by the task), and a
# RealSense-D435-like RGB-D camera facing the robot. World frame W: table top
# is z = 0, robot base at the origin, +x forward.
base: station_base.yaml
directives:
- add_model:
    name: peas_can
    file: package://orion_drake_models/can/can.sdf
- add_model:
    name: plate
    file: package://orion_drake_models/plate/plate.sdf
objects: [peas_can, plate]
