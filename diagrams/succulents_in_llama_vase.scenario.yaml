# Station for the succulents_in_llama_vase task: a Franka Panda on a table,
# a pot of succulents and a llama-shaped vase (free bodies; their poses are sampled per
# episode by the task), and a RealSense-D435-like RGB-D camera facing the robot.
# World frame W: table top is z = 0, robot base at the origin, +x forward.
base: station_base.yaml
directives:
- add_model:
    name: succulent_pot
    file: package://orion_drake_models/succulent_pot/succulent_pot.sdf
- add_model:
    name: llama_vase
    file: package://orion_drake_models/llama_vase/llama_vase.sdf
objects: [succulent_pot, llama_vase]
