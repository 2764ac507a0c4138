"""Visual settings of synthetic demonstrations: kitchen, office, outdoor.

They differ on the ORION paper's axes: table surface and background
colours/textures, lighting, the tripod camera's height and angle, and the
props standing around. Angles in radians, lengths in metres; the demo world D
has the table top at z = 0 and the person standing at -x.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np


@dc.dataclass(frozen=True)
class Light:
    kind: str  # "directional" or "point"
    colour: tuple[float, float, float]
    intensity: float
    direction: tuple[float, float, float] = (0.0, 0.0, -1.0)
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dc.dataclass(frozen=True)
class Prop:
    """A static object away from the task objects (a distractor)."""

    name: str
    shape: str  # "box" or "cylinder"
    size: tuple[float, ...]  # box (x, y, z) or cylinder (radius, length)
    colour: tuple[float, float, float]


@dc.dataclass(frozen=True)
class Setting:
    name: str
    table_texture: str
    table_tint: tuple
    """Two RGB colours (dark, light) of the table texture."""
    background: tuple[float, float, float]
    """Colour behind everything (sky, far walls)."""
    walls: tuple[tuple[str, tuple], ...]
    """(texture, (dark, light)) of the back and side walls; empty outdoors."""
    ground: tuple[str, tuple]
    lights: tuple[Light, ...]
    camera_azimuth: tuple[float, float]
    """Range of the tripod's bearing around the workspace, from +x, rad (the
    person stands at -x: the tripod is across the table from them)."""
    camera_height: tuple[float, float]
    """Range of the camera's height above the table, m."""
    camera_distance: tuple[float, float]
    """Range of the camera's horizontal distance to the workspace centre, m."""
    props: tuple[Prop, ...]
    skin_tone: tuple[float, float, float]
    sleeve: tuple[float, float, float]
    shadows: bool = False


SETTINGS = {
    "kitchen": Setting(
        name="kitchen",
        table_texture="wood",
        table_tint=((0.62, 0.47, 0.30), (0.86, 0.72, 0.52)),
        background=(0.93, 0.90, 0.84),
        walls=(("tiles", ((0.0, 0.0, 0.0), (0.93, 0.94, 0.92))),
               ("plaster", ((0.85, 0.80, 0.60), (0.95, 0.90, 0.70)))),
        ground=("tiles", ((0.0, 0.0, 0.0), (0.55, 0.40, 0.32))),
        lights=(Light("point", (1.0, 0.93, 0.80), 0.75, position=(0.2, 0.3, 1.4)),
                Light("directional", (1.0, 0.95, 0.85), 0.5, direction=(0.3, -0.2, -1.0))),
        camera_azimuth=(np.radians(-55), np.radians(-30)),
        camera_height=(0.42, 0.55),
        camera_distance=(0.62, 0.75),
        props=(Prop("cutting_board", "box", (0.30, 0.20, 0.015), (0.78, 0.60, 0.38)),
               Prop("bottle", "cylinder", (0.035, 0.22), (0.20, 0.55, 0.30))),
        skin_tone=(0.87, 0.68, 0.56),
        sleeve=(0.75, 0.20, 0.18),
    ),
    "office": Setting(
        name="office",
        table_texture="speckle",
        table_tint=((0.40, 0.42, 0.45), (0.60, 0.62, 0.66)),
        background=(0.80, 0.84, 0.90),
        walls=(("plaster", ((0.62, 0.68, 0.78), (0.72, 0.78, 0.88))),
               ("plaster", ((0.70, 0.70, 0.72), (0.82, 0.82, 0.84)))),
        ground=("carpet", ((0.22, 0.24, 0.32), (0.34, 0.36, 0.46))),
        lights=(Light("directional", (0.92, 0.96, 1.0), 0.9, direction=(0.0, 0.1, -1.0)),
                Light("directional", (0.85, 0.90, 1.0), 0.35, direction=(-0.6, 0.5, -0.4))),
        camera_azimuth=(np.radians(50), np.radians(75)),
        camera_height=(0.58, 0.70),
        camera_distance=(0.58, 0.70),
        props=(Prop("books", "box", (0.22, 0.16, 0.06), (0.15, 0.25, 0.55)),
               Prop("laptop", "box", (0.33, 0.23, 0.02), (0.25, 0.25, 0.27))),
        skin_tone=(0.63, 0.45, 0.34),
        sleeve=(0.18, 0.22, 0.35),
    ),
    "outdoor": Setting(
        name="outdoor",
        table_texture="planks",
        table_tint=((0.28, 0.22, 0.16), (0.52, 0.44, 0.34)),
        background=(0.55, 0.74, 0.95),
        walls=(),
        ground=("grass", ()),
        lights=(Light("directional", (1.0, 0.97, 0.88), 1.3, direction=(0.5, 0.4, -0.8)),
                Light("directional", (0.60, 0.72, 0.95), 0.35, direction=(-0.4, -0.3, -0.6))),
        camera_azimuth=(np.radians(-15), np.radians(10)),
        camera_height=(0.30, 0.40),
        camera_distance=(0.65, 0.78),
        props=(Prop("plant_pot", "cylinder", (0.06, 0.12), (0.70, 0.35, 0.20)),
               Prop("stone", "box", (0.09, 0.07, 0.05), (0.50, 0.50, 0.48))),
        skin_tone=(0.93, 0.76, 0.66),
        sleeve=(0.85, 0.80, 0.30),
        shadows=True,
    ),
}


def get_setting(name: str) -> Setting:
    from orion_drake.errors import OrionError

    try:
        return SETTINGS[name]
    except KeyError:
        raise OrionError(f"unknown setting '{name}' (known: {', '.join(SETTINGS)})") from None
