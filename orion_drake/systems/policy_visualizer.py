"""``PolicyVisualizer``: the policy's mind in Meshcat, one drawing per decision.

Input ``mode`` (the sequencer's ``SequencerState``). At each decision that
made a plan, it draws under ``/orion_policy/decision_K``:

- ``observed/<id>``  the observed cloud of each plan object, in that object's
                     colour (its plan match); ``observed/others``: the rest, grey;
- ``demo/target``, ``demo/reference``  the demo clouds registered onto them (light);
- ``keypoints``      the warped keypoint paths (one line each);
- ``goal``           the target's observed cloud moved to its goal, with a triad;
- ``gripper_path``   the planned tool path of the carry, with a triad at the grasp.

While Meshcat records, decision K is shown from its time on and hidden when
the next one comes, so the recording shows why a trial went as it did. The
decisions drawn so far are this system's discrete state.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Cylinder, Meshcat, Rgba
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
        self._drawn = self.DeclareDiscreteState([-1.0])
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _update(self, context, discrete_state):
        view = self._mode.Eval(context).view
        last = int(context.get_discrete_state(self._drawn).GetAtIndex(0))
        if view is None or view.step_index <= last:
            return
        t = context.get_time()
        path = f"{self._prefix}/decision_{view.step_index}"
        self._draw(path, view)
        # The times count only in a recording; live, the last call holds.
        self._meshcat.SetProperty(path, "visible", False, 0.0)
        self._meshcat.SetProperty(path, "visible", True, t)
        if last >= 0:
            self._meshcat.SetProperty(f"{self._prefix}/decision_{last}", "visible", False, t)
        discrete_state.get_mutable_vector(self._drawn).SetAtIndex(0, view.step_index)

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
