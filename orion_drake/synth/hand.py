"""A human right hand and forearm for the synthetic demonstrator: a palm, five
jointed fingers (three phalanges each, the thumb's included) and a forearm with
a sleeve, all primitives in skin colour, posed kinematically.

Hand frame H (at the palm's centre): +z_H the palm normal (towards a grasped
object), +y_H along the fingers (wrist to fingertips), +x_H = y_H x z_H (the
thumb side). A power grasp wraps the fingers around a vertical cylinder whose
axis is parallel to x_H, at distance ``radius + palm thickness / 2`` along z_H;
the fingers curl round one side and the thumb round the other. ``closure`` 0 is
the open hand, 1 the hand closed on the object. Lengths in metres.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.geometry import Box, Capsule
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia, UnitInertia

PALM_SIZE = (0.080, 0.092, 0.026)
"""Palm box along (x_H, y_H, z_H), m."""


@dc.dataclass(frozen=True)
class Digit:
    name: str
    base: tuple[float, float, float]
    """Knuckle position in H, m."""
    lengths: tuple[float, float, float]
    radius: float
    mirrored: bool = False
    """The thumb curls towards -y_H (it opposes the fingers)."""
    base_angle: float = 0.0
    """Direction of the first phalanx in its curl plane at rest, rad."""


DIGITS = (
    Digit("thumb", (0.030, -0.018, 0.006), (0.040, 0.032, 0.026), 0.0105, mirrored=True,
          base_angle=0.35),
    Digit("index", (0.029, 0.046, 0.0), (0.040, 0.024, 0.020), 0.0088),
    Digit("middle", (0.010, 0.046, 0.0), (0.044, 0.027, 0.021), 0.0092),
    Digit("ring", (-0.009, 0.046, 0.0), (0.041, 0.026, 0.020), 0.0087),
    Digit("little", (-0.027, 0.044, 0.0), (0.032, 0.019, 0.018), 0.0078),
)

OPEN_FLEX = (0.12, 0.10, 0.08)
"""Joint flexion of the relaxed open hand, rad."""
MAX_FLEX = 1.7


def _wrap_chain(start, angle, lengths, centre, radius):
    """Joint points of a planar chain curling (towards +z) around a circle.

    Each phalanx flexes by the least angle that brings its end onto the circle
    (``radius`` includes the finger's own radius), so the finger touches the
    object without entering it."""
    points = [np.asarray(start, float)]
    p = points[0]
    phi = angle
    for length in lengths:
        def end(delta):
            return p + length * np.array([np.cos(phi + delta), np.sin(phi + delta)])

        deltas = np.linspace(0.0, MAX_FLEX, 171)
        inside = [np.linalg.norm(end(d) - centre) <= radius for d in deltas]
        if inside[0]:
            delta = 0.0
        elif any(inside):
            k = inside.index(True)
            lo, hi = deltas[k - 1], deltas[k]
            for _ in range(30):
                mid = 0.5 * (lo + hi)
                if np.linalg.norm(end(mid) - centre) <= radius:
                    hi = mid
                else:
                    lo = mid
            delta = lo
        else:
            delta = MAX_FLEX
        phi += delta
        p = p + length * np.array([np.cos(phi), np.sin(phi)])
        points.append(p)
    return points


def _open_chain(start, angle, lengths):
    points = [np.asarray(start, float)]
    phi = angle
    for length, flex in zip(lengths, OPEN_FLEX):
        phi += flex
        points.append(points[-1] + length * np.array([np.cos(phi), np.sin(phi)]))
    return points


class HumanHand:
    """Geometry and kinematics of the hand. ``scale`` resizes everything."""

    def __init__(self, scale: float = 1.0):
        self.scale = scale
        self.palm_size = tuple(scale * s for s in PALM_SIZE)
        self.digits = [dc.replace(d, base=tuple(scale * b for b in d.base),
                                  lengths=tuple(scale * l for l in d.lengths),
                                  radius=scale * d.radius) for d in DIGITS]
        self._closed_cache: dict[tuple[str, float], list] = {}
        self.segment_names = ["palm", "forearm", "sleeve"] + [
            f"{d.name}_{k}" for d in self.digits for k in range(1, 4)]

    # -- kinematics ----------------------------------------------------------
    def _digit_points_H(self, digit: Digit, closure: float, object_radius: float) -> np.ndarray:
        """Joint points (4, 3) of a digit in H."""
        x, y, z = digit.base
        sign = -1.0 if digit.mirrored else 1.0
        # Curl plane coordinates (a, b): a along sign * y_H, b along z_H.
        start = np.array([sign * y, z])
        centre = np.array([0.0, object_radius + self.palm_size[2] / 2])
        key = (digit.name, round(float(object_radius), 9))
        if key not in self._closed_cache:  # The closed pose depends on the object only.
            self._closed_cache[key] = _wrap_chain(start, digit.base_angle, digit.lengths, centre,
                                                  object_radius + digit.radius)
        closed = self._closed_cache[key]
        opened = _open_chain(start, digit.base_angle, digit.lengths)
        s = float(np.clip(closure, 0.0, 1.0))
        points = []
        for po, pc in zip(opened, closed):
            a, b = (1 - s) * po + s * pc
            points.append([x, sign * a, b])
        points = np.array(points)
        if digit.mirrored:
            # The open thumb stands out to the side (abduction), closing in.
            spread = (1 - s) * np.array([0.022, 0.01, -0.012]) * self.scale
            points[1:] += spread * np.linspace(0.5, 1.0, len(points) - 1)[:, None]
        return points

    def segment_poses(self, X_WH: RigidTransform, closure: float,
                      object_radius: float) -> dict[str, RigidTransform]:
        """Pose of every segment's geometry frame in W (capsules along their z)."""
        poses = {"palm": X_WH}
        for digit in self.digits:
            points = X_WH @ self._digit_points_H(digit, closure, object_radius).T
            for k in range(3):
                poses[f"{digit.name}_{k + 1}"] = _segment_pose(points[:, k], points[:, k + 1])
        wrist = X_WH @ np.array([0.0, -self.palm_size[1] / 2 - 0.012 * self.scale, -0.002])
        direction = X_WH.rotation() @ _unit([0.40, -1.0, -0.12])
        elbow = wrist + 0.27 * self.scale * direction
        poses["forearm"] = _segment_pose(wrist, elbow)
        poses["sleeve"] = _segment_pose(elbow - 0.05 * direction, elbow + 0.30 * direction)
        return poses

    def fingertips_W(self, X_WH: RigidTransform, closure: float, object_radius: float) -> np.ndarray:
        """Fingertip positions (5, 3) in W: thumb, index, middle, ring, little."""
        return np.array([
            X_WH @ self._digit_points_H(d, closure, object_radius)[-1] for d in self.digits
        ])

    # -- geometry --------------------------------------------------------------
    def segment_shapes(self) -> dict[str, object]:
        shapes = {"palm": Box(*self.palm_size),
                  "forearm": Capsule(0.029 * self.scale, 0.27 * self.scale),
                  "sleeve": Capsule(0.045 * self.scale, 0.35 * self.scale)}
        for d in self.digits:
            for k, length in enumerate(d.lengths):
                shapes[f"{d.name}_{k + 1}"] = Capsule(d.radius, length)
        return shapes

    def add_to_plant(self, plant: MultibodyPlant, skin, sleeve) -> dict[str, object]:
        """Adds one free body per segment with its visual geometry; returns the
        bodies by segment name."""
        bodies = {}
        instance = plant.AddModelInstance("human_hand")
        inertia = SpatialInertia(0.05, np.zeros(3), UnitInertia.SolidSphere(0.01))
        for name, shape in self.segment_shapes().items():
            body = plant.AddRigidBody(f"hand_{name}", instance, inertia)
            colour = sleeve if name == "sleeve" else skin
            # Knuckles a touch darker than the phalanges, so the fingers read.
            if name.endswith("_1"):
                colour = tuple(0.95 * c for c in colour)
            plant.RegisterVisualGeometry(body, RigidTransform(), shape, f"hand_{name}",
                                         np.array([*colour, 1.0]))
            bodies[name] = body
        return bodies


def _unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def _segment_pose(p0: np.ndarray, p1: np.ndarray) -> RigidTransform:
    """Frame at the midpoint of p0-p1 with z along it."""
    z = _unit(p1 - p0)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = _unit(np.cross(helper, z))
    y = np.cross(z, x)
    return RigidTransform(RotationMatrix(np.column_stack([x, y, z])), 0.5 * (p0 + p1))
