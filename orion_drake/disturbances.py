"""Disturbances of a trial (``variation.Disturbance``), applied to the
simulated world by the rollout when their moment comes: the world's side,
which the policy never reads. It sees the result in its camera.

- ``push``: before the ``attempt``-th grasp of the episode closes, the object
  under the gripper's grasp pose is moved ``distance`` along ``direction``
  on the table and turned by ``yaw`` (a person nudging it);
- ``knock``: during the ``attempt``-th carry, the object in the hand is taken
  out of it and set upright on the table beside the hand (it slipped, or was
  knocked out).

The moment is found from the policy's ``mode`` (a ``SequencerState``): its
joint plan's phase labels give each grasp's approach (from the end of the
last carry, release or retreat to where the ``grasp`` phase starts) and each
carry; the disturbance comes ``fraction`` of the way through its window. A
move is put where the object stays clear of the others (1 cm), within the
robot's reach and in the camera's view; when no such place is found nothing
is done and the record says so.

With a Meshcat, an applied disturbance is drawn under ``/orion_lab/
disturbance`` from its moment on (``draw_disturbance``): a red disc where
the object stood and a red line to where it was put.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Cylinder, Rgba
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialVelocity

from orion_drake.station import ARM_JOINTS, TOOL_FRAME
from orion_drake.variation import Disturbance

REACH = (0.30, 0.78)
"""Horizontal distance from the robot base where a moved object may land, m."""
CLEARANCE = 0.01
"""Gap kept between a moved object's footprint and the others', m."""
NEAR_TOOL = 0.12
"""An object within this of the tool is the one grasped or held, m."""
KNOCK_GAP = 0.04
"""A knocked object lands this far outside the hand's axis (plus its radius), m."""
_AFTER_GRASP = {"carry", "release", "retreat", "hold", "lift"}


def _runs(labels: list[str], name: str):
    """(first, last) knot indices of each run of consecutive ``name`` labels
    (from the second knot: the first is the plan's start)."""
    i = 1
    while i < len(labels):
        if labels[i] == name:
            j = i
            while j + 1 < len(labels) and labels[j + 1] == name:
                j += 1
            yield i, j
            i = j
        i += 1


def approach_windows(labels: list[str], times: np.ndarray) -> list[tuple[float, float, int]]:
    """Each grasp's approach in a joint plan: (start, end, index of the grasp
    phase's last knot), s from the plan's start: from the last knot of a
    carry, release, retreat, hold or lift before it (or the plan's start) to
    where the grasp phase starts."""
    out = []
    for first, last in _runs(labels, "grasp"):
        after = [k for k in range(1, first) if labels[k] in _AFTER_GRASP]
        start = float(times[after[-1]]) if after else 0.0
        out.append((start, float(times[first - 1]), last))
    return out


def carry_windows(labels: list[str], times: np.ndarray) -> list[tuple[float, float, int]]:
    """Each carry in a joint plan: (start, end, its last knot), s from the plan's start."""
    return [(float(times[first - 1]), float(times[last]), last)
            for first, last in _runs(labels, "carry")]


class Disturber:
    """Applies one ``Disturbance`` during a rollout (``check`` after each of
    the runner's steps); ``record`` says what it did (JSON)."""

    def __init__(self, disturbance: Disturbance, plant, objects: dict[str, float],
                 rest_heights: dict[str, float], in_view=None, meshcat=None):
        """``objects``: body name -> footprint radius (m) of every free object
        (task objects and distractors); ``rest_heights``: name -> z (m) of its
        frame standing on the table (the layout's); ``in_view(name, X_WO)``:
        whether the camera would see the object there (None: not checked);
        ``meshcat``: where an applied disturbance is drawn (None: nowhere)."""
        self.disturbance = disturbance
        self.plant = plant
        self.objects = dict(objects)
        self.rest_heights = dict(rest_heights)
        self.in_view = in_view
        self.meshcat = meshcat
        self._scratch = plant.CreateDefaultContext()
        self._plans: list[float] = []
        self._windows: list[tuple[float, float, float, np.ndarray]] = []
        self.record: dict = {**disturbance.to_json(), "applied": False,
                             "why_not": "its moment did not come"}
        self._done = False

    def check(self, root_context, mode) -> None:
        """Applies the disturbance if the episode is at its moment; ``mode``
        is the policy's ``SequencerState`` now."""
        if self._done or mode.mode != "execute" or mode.plan is None:
            return
        self._register(mode)
        if len(self._windows) <= self.disturbance.attempt:
            return
        t0, t1, _, q = self._windows[self.disturbance.attempt]
        if root_context.get_time() < t0 + self.disturbance.fraction * (t1 - t0):
            return
        self._done = True
        plant_context = self.plant.GetMyMutableContextFromRoot(root_context)
        moved = (self._push if self.disturbance.kind == "push" else self._knock)(plant_context, q)
        self.record.update(moved, time_s=round(root_context.get_time(), 3))
        if self.meshcat is not None and self.record["applied"]:
            draw_disturbance(self.meshcat, self.record, self.objects[self.record["object"]])

    def _register(self, mode) -> None:
        """Adds the windows of a plan not seen before (times in the episode's clock)."""
        if mode.t_start in self._plans:
            return
        self._plans.append(mode.t_start)
        plan = mode.plan
        windows = (approach_windows if self.disturbance.kind == "push" else carry_windows)(
            plan.labels, plan.times)
        for start, end, knot in windows:
            self._windows.append((mode.t_start + start, mode.t_start + end,
                                  mode.t_start + plan.times[knot], plan.q[knot]))

    def _tool_position(self, q: np.ndarray) -> np.ndarray:
        panda = self.plant.GetModelInstanceByName("panda")
        for name, value in zip(ARM_JOINTS, q):
            self.plant.GetJointByName(name, panda).set_angle(self._scratch, float(value))
        return self.plant.CalcPointsPositions(self._scratch, self.plant.GetFrameByName(TOOL_FRAME),
                                              np.zeros(3), self.plant.world_frame()).ravel()

    def _pose(self, plant_context, name: str) -> RigidTransform:
        body = self.plant.GetBodyByName(name, self.plant.GetModelInstanceByName(name))
        return self.plant.EvalBodyPoseInWorld(plant_context, body)

    def _nearest(self, plant_context, p_W: np.ndarray, horizontal: bool) -> str | None:
        best, best_d = None, NEAR_TOOL
        for name in self.objects:
            d = self._pose(plant_context, name).translation() - p_W
            d = np.linalg.norm(d[:2] if horizontal else d)
            if d < best_d:
                best, best_d = name, d
        return best

    def _push(self, plant_context, q_grasp: np.ndarray) -> dict:
        """Moves the object under the grasp pose ``q_grasp`` (arm joints)."""
        name = self._nearest(plant_context, self._tool_position(q_grasp), horizontal=True)
        if name is None:
            return {"why_not": "no object under the grasp"}
        X = self._pose(plant_context, name)
        return self._move(plant_context, name, X, X.translation()[:2], self.disturbance.distance,
                          X.translation()[2])

    def _knock(self, plant_context, q_unused) -> dict:
        """Takes the object nearest the tool out of the hand, onto the table."""
        positions = [self.plant.GetJointByName(n).get_angle(plant_context) for n in ARM_JOINTS]
        p_WG = self._tool_position(np.asarray(positions))
        name = self._nearest(plant_context, p_WG, horizontal=False)
        if name is None:
            return {"why_not": "nothing in the hand"}
        X = self._pose(plant_context, name)
        rest_z = self.rest_heights.get(name, 0.0)
        if X.translation()[2] < rest_z + 0.01:
            return {"why_not": f"{name} is not lifted"}
        upright = RigidTransform(RotationMatrix.MakeZRotation(
            float(np.arctan2(X.rotation().matrix()[1, 0], X.rotation().matrix()[0, 0]))),
            X.translation())
        return self._move(plant_context, name, upright, p_WG[:2],
                          max(self.disturbance.distance, self.objects[name] + KNOCK_GAP), rest_z)

    def _move(self, plant_context, name: str, X_WO: RigidTransform, centre: np.ndarray,
              distance: float, z: float) -> dict:
        """Puts ``name`` ``distance`` from ``centre`` (xy, m) along the
        disturbance's direction (or the nearest direction that lands it
        clear, reachable and in view), turned by its yaw, at height ``z``."""
        R = RotationMatrix.MakeZRotation(self.disturbance.yaw) @ X_WO.rotation()
        for k in range(24):
            turn = (k + 1) // 2 * (1 if k % 2 else -1) * np.pi / 12
            bearing = self.disturbance.direction + turn
            p = np.r_[centre + distance * np.array([np.cos(bearing), np.sin(bearing)]), z]
            X_new = RigidTransform(R, p)
            if self._free(plant_context, name, p[:2]) and \
                    (self.in_view is None or self.in_view(name, X_new)):
                body = self.plant.GetBodyByName(name, self.plant.GetModelInstanceByName(name))
                self.plant.SetFreeBodyPose(plant_context, body, X_new)
                self.plant.SetFreeBodySpatialVelocity(
                    plant_context, body, SpatialVelocity(np.zeros(3), np.zeros(3)))
                moved = float(np.linalg.norm(p[:2] - X_WO.translation()[:2]))
                return {"applied": True, "why_not": None, "object": name,
                        "moved_m": round(moved, 4),
                        "p_WO_from": [round(float(v), 4) for v in X_WO.translation()],
                        "p_WO": [round(float(v), 4) for v in p]}
        return {"why_not": f"no free place for {name}"}

    def _free(self, plant_context, name: str, p_xy: np.ndarray) -> bool:
        if not REACH[0] <= np.linalg.norm(p_xy) <= REACH[1]:
            return False
        r = self.objects[name]
        return all(np.linalg.norm(self._pose(plant_context, other).translation()[:2] - p_xy)
                   > r + r_other + CLEARANCE
                   for other, r_other in self.objects.items() if other != name)


DISTURBANCE_RGBA = Rgba(0.9, 0.1, 0.1, 0.5)


def draw_disturbance(meshcat, record: dict, radius: float, prefix: str = "/orion_lab") -> None:
    """An applied disturbance (a ``Disturber.record``) in Meshcat, shown from
    its time on in a recording: ``disturbance/from`` a red disc of the
    object's footprint ``radius`` (m) where it stood, ``disturbance/path`` a
    red line from there to where it was put (W, 5 mm above the table)."""
    path = f"{prefix}/disturbance"
    p_from, p_to = np.asarray(record["p_WO_from"], float), np.asarray(record["p_WO"], float)
    lift = np.array([0.0, 0.0, 0.005])
    meshcat.SetObject(f"{path}/from", Cylinder(radius, 0.002), DISTURBANCE_RGBA)
    meshcat.SetTransform(f"{path}/from", RigidTransform(np.r_[p_from[:2], p_to[2]] + lift))
    meshcat.SetLine(f"{path}/path", np.c_[p_from + lift, p_to + lift], 4.0,
                    Rgba(0.9, 0.1, 0.1, 1.0))
    meshcat.SetProperty(path, "visible", False, 0.0)
    meshcat.SetProperty(path, "visible", True, float(record["time_s"]))
