"""orion_drake: ORION (vision-based manipulation from a single human video with
Open-world Object Graphs, CoRL 2024) as a Drake systems diagram.

Entry points:
  python -m orion_drake.run --task mug_on_coaster     run a rollout
  orion_drake.station.MakeStation(scenario)           build the simulated station
"""

__version__ = "0.1.0"
