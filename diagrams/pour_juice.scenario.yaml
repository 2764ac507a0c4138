# Station for the pour_juice task: a Franka Panda on a table, a juice box and a
# bowl (free bodies; their poses are sampled per episode by the task), and a
# RealSense-D435-like RGB-D camera facing the robot. World frame W: table top
# is z = 0, robot base at the origin, +x forward.
base: station_base.yaml
directives:
- add_model:
    name: juice_box
    file: package://orion_drake_models/juice_box/juice_box.sdf
- add_model:
    name: bowl
    file: package://orion_drake_models/bowl/bowl.sdf
objects: [juice_box, bowl]
