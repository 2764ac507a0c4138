"""``PolicyVisualizer``: the policy's mind in Meshcat, one drawing per decision.

Input ``mode`` (the sequencer's ``SequencerState``). At each decision that
made a plan, it draws under ``/orion_policy/decision_K``:

- ``observed/<id>``  the observed cloud of each plan object, in that object's
                     colour (its plan match); ``observed/others``: the rest, grey;
- ``demo/target``, ``demo/reference``  the demo clouds registered onto them (light);
- ``keypoints``      the warped keypoint paths (one line each);
- ``goal``           the target's observed cloud moved to its goal, with a triad;
- ``gripper_path``   the planned tool path of the carry, with a triad at the grasp;
- ``retry``          a decision that plans a step again (the log's ``retry``:
                     a recovery): an orange ring around the target's cloud;
- ``cut_short``      shown from the moment the step was cut short (the target
                     gone before the grasp, or the hand closed on nothing in
                     the carry): a red ball at its grasp.

While Meshcat records, decision K is shown from its time on and hidden when
the next one comes, so the recording shows why a trial went as it did. The
last decision drawn and whether its cut was drawn are this system's discrete
state.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Cylinder, Meshcat, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.perception import BaseField, Fields, PointCloud
from pydrake.systems.framework import LeafSystem

from orion_drake.policy.step_planning import DecisionView
from orion_drake.systems.sequencer import SequencerState

PALETTE = [Rgba(0.90, 0.25, 0.20, 1), Rgba(0.20, 0.45, 0.90, 1), Rgba(0.15, 0.70, 0.30, 1),
           Rgba(0.95, 0.65, 0.10, 1), Rgba(0.60, 0.30, 0.80, 1), Rgba(0.10, 0.75, 0.75, 1)]
"""Plan object colours, by the order of the plan's object ids."""
GREY = Rgba(0.6, 0.6, 0.6, 1)


class PolicyVisualizer(LeafSystem):
    def __init__(self, meshcat: Meshcat, object_ids: list[str], period: float = 0.05,
                 prefix: str = "/orion_policy"):
        """``object_ids``: the plan's object ids (their order picks their colours)."""
        super().__init__()
        self._meshcat = meshcat
        self._colours = {pid: PALETTE[i % len(PALETTE)] for i, pid in enumerate(object_ids)}
        self._prefix = prefix
        self._mode = self.DeclareAbstractInputPort("mode", AbstractValue.Make(SequencerState()))
        self._drawn = self.DeclareDiscreteState([-1.0, 0.0])
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _update(self, context, discrete_state):
        mode = self._mode.Eval(context)
        view = mode.view
        drawn = context.get_discrete_state(self._drawn)
        last, cut_drawn = int(drawn.GetAtIndex(0)), drawn.GetAtIndex(1) > 0
        if view is None:
            return
        t = context.get_time()
        path = f"{self._prefix}/decision_{view.step_index}"
        record = mode.decisions[view.step_index] if view.step_index < len(mode.decisions) else {}
        if view.step_index <= last:
            if record.get("cut_short") and not cut_drawn:
                self._draw_cut(path, view, t)
                discrete_state.get_mutable_vector(self._drawn).SetAtIndex(1, 1.0)
            return
        self._draw(path, view)
        if record.get("retry"):
            _ring(self._meshcat, f"{path}/retry", view.observed_W.get(view.target, view.demo_target_W))
        # The times count only in a recording; live, the last call holds.
        self._meshcat.SetProperty(path, "visible", False, 0.0)
        self._meshcat.SetProperty(path, "visible", True, t)
        if last >= 0:
            self._meshcat.SetProperty(f"{self._prefix}/decision_{last}", "visible", False, t)
        discrete_state.get_mutable_vector(self._drawn).SetFromVector([view.step_index, 0.0])

    def _draw_cut(self, path: str, view: DecisionView, t: float) -> None:
        """A red ball at the step's grasp, from time ``t`` (s) on."""
        cut = f"{path}/cut_short"
        self._meshcat.SetObject(cut, Sphere(0.02), Rgba(0.9, 0.1, 0.1, 0.7))
        self._meshcat.SetTransform(cut, RigidTransform(view.X_WG_path[0][:3, 3]))
        self._meshcat.SetProperty(cut, "visible", False, 0.0)
        self._meshcat.SetProperty(cut, "visible", True, t)

    def _draw(self, path: str, view: DecisionView) -> None:
        m = self._meshcat
        for pid, points in view.observed_W.items():
            _cloud(m, f"{path}/observed/{pid}", points, self._colours.get(pid, GREY), 0.004)
        _cloud(m, f"{path}/observed/others", view.others_W, GREY, 0.003)
        colour = self._colours.get(view.target, GREY)
        _cloud(m, f"{path}/demo/target", view.demo_target_W, _light(colour), 0.003)
        if view.demo_reference_W is not None:
            _cloud(m, f"{path}/demo/reference", view.demo_reference_W,
                   _light(self._colours.get(view.reference, GREY)), 0.003)
        for k in range(view.keypoints_W.shape[1]):
            m.SetLine(f"{path}/keypoints/{k}", view.keypoints_W[:, k, :].T, 1.0, _light(colour))
        _cloud(m, f"{path}/goal/target", view.goal_target_W, colour, 0.002)
        tool = np.array([X[:3, 3] for X in view.X_WG_path])
        if len(tool) > 1:
            m.SetLine(f"{path}/gripper_path", tool.T, 3.0, Rgba(0.1, 0.1, 0.1, 1))
        _triad(m, f"{path}/gripper_path/grasp", RigidTransform(view.X_WG_path[0]))
        _triad(m, f"{path}/goal/release", RigidTransform(view.X_WG_path[-1]))


def _light(c: Rgba) -> Rgba:
    return Rgba(0.5 + 0.5 * c.r(), 0.5 + 0.5 * c.g(), 0.5 + 0.5 * c.b(), 0.6)


def _cloud(meshcat: Meshcat, path: str, points_W: np.ndarray, rgba: Rgba, size: float) -> None:
    points_W = np.asarray(points_W, float).reshape(-1, 3)
    cloud = PointCloud(len(points_W), Fields(BaseField.kXYZs))
    cloud.mutable_xyzs()[:] = points_W.T
    meshcat.SetObject(path, cloud, point_size=size, rgba=rgba)


def _ring(meshcat: Meshcat, path: str, points_W: np.ndarray, segments: int = 48) -> None:
    """An orange horizontal ring around ``points_W`` (W, m), 1 cm outside
    their footprint, at their lowest point."""
    points_W = np.asarray(points_W, float).reshape(-1, 3)
    centre = points_W.mean(axis=0)
    radius = float(np.max(np.linalg.norm(points_W[:, :2] - centre[:2], axis=1))) + 0.01
    a = np.linspace(0.0, 2.0 * np.pi, segments + 1)
    ring = np.c_[centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a),
                 np.full_like(a, points_W[:, 2].min() + 0.003)]
    meshcat.SetLine(path, ring.T, 4.0, Rgba(1.0, 0.55, 0.0, 1.0))


def _triad(meshcat: Meshcat, path: str, X_WF: RigidTransform, length: float = 0.05,
           radius: float = 0.002) -> None:
    """Three cylinders along the x (red), y (green) and z (blue) axes of F."""
    meshcat.SetTransform(path, X_WF)
    for axis, rgba, R in (("x", Rgba(1, 0, 0, 1), RotationMatrix.MakeYRotation(np.pi / 2)),
                          ("y", Rgba(0, 1, 0, 1), RotationMatrix.MakeXRotation(-np.pi / 2)),
                          ("z", Rgba(0, 0, 1, 1), RotationMatrix())):
        X = RigidTransform(R, R.multiply([0.0, 0.0, length / 2]))
        meshcat.SetObject(f"{path}/{axis}", Cylinder(radius, length), rgba)
        meshcat.SetTransform(f"{path}/{axis}", X)
