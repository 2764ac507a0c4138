"""orion_drake: ORION (vision-based manipulation from a single human video with
Open-world Object Graphs, CoRL 2024) as a Drake systems diagram.

Entry points:
  python -m orion_drake.run --task mug_on_coaster     run a rollout
  orion_drake.station.MakeStation(scenario)           build the simulated station
"""

import os as _os

# FFmpeg (inside OpenCV) would print its own lines on broken videos; the
# readers report those as one clear error instead.
_os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")

__version__ = "0.1.0"
