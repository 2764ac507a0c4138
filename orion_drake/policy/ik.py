"""Inverse kinematics of the Panda's tool frame with Drake's ``InverseKinematics``.

``PandaKinematics`` holds a plant with the Panda alone (base welded where the
station has it), so IK never touches the simulation's plant or its objects.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.solvers import Solve

from orion_drake.errors import OrionError
from orion_drake.resources import MODELS_PACKAGE, add_models_package

PANDA_URL = f"package://{MODELS_PACKAGE}/panda/panda.urdf"

# Points (in their body frames, m) that must stay above the table: the
# fingertips and the lower corners of the hand.
CLEARANCE_POINTS = {
    "panda_leftfinger": [[0.01, 0.012, 0.054], [-0.01, 0.012, 0.054]],
    "panda_rightfinger": [[0.01, -0.012, 0.054], [-0.01, -0.012, 0.054]],
    "panda_hand": [[sx * 0.0275, sy * 0.1, 0.058] for sx in (-1, 1) for sy in (-1, 1)],
}


class IkError(OrionError):
    """No joint configuration reaches the requested tool pose."""


class PandaKinematics:
    """Forward and inverse kinematics of the Panda's ``panda_tool`` frame.

    ``X_WBase``: pose of ``panda_link0`` in the world. Joint vectors ``q`` are the
    7 arm joints, rad; the fingers are held at ``finger_q`` for kinematics.
    """

    def __init__(self, X_WBase: RigidTransform = RigidTransform(), finger_q: float = 0.04):
        self.X_WBase = X_WBase
        self.plant = MultibodyPlant(time_step=0.0)
        parser = Parser(self.plant)
        add_models_package(parser.package_map())
        (self.model,) = parser.AddModels(url=PANDA_URL)
        self.plant.WeldFrames(
            self.plant.world_frame(),
            self.plant.GetFrameByName("panda_link0", self.model),
            X_WBase,
        )
        self.plant.Finalize()
        self.context = self.plant.CreateDefaultContext()
        self.tool = self.plant.GetFrameByName("panda_tool", self.model)
        self.finger_q = finger_q
        self.q_lower = self.plant.GetPositionLowerLimits()[:7].copy()
        self.q_upper = self.plant.GetPositionUpperLimits()[:7].copy()

    def _full(self, q: np.ndarray) -> np.ndarray:
        return np.concatenate([np.asarray(q, float)[:7], [self.finger_q, self.finger_q]])

    def X_WG(self, q: np.ndarray) -> RigidTransform:
        """Pose of the tool frame G in the world at arm joints ``q``."""
        self.plant.SetPositions(self.context, self._full(q))
        return self.tool.CalcPoseInWorld(self.context)

    def link_origins(self, q: np.ndarray) -> np.ndarray:
        """(9, 3) origins of panda_link0..7 and the tool frame in W at ``q``, m:
        the robot's link chain, for masking it out of the camera's depth."""
        self.plant.SetPositions(self.context, self._full(q))
        names = [f"panda_link{i}" for i in range(8)]
        frames = [self.plant.GetFrameByName(n, self.model) for n in names] + [self.tool]
        return np.array([f.CalcPoseInWorld(self.context).translation() for f in frames])

    def solve(
        self,
        X_WG: RigidTransform,
        q_seed: np.ndarray,
        q_nominal: np.ndarray | None = None,
        position_tolerance: float = 0.002,
        angle_tolerance: float = 0.02,
        table_clearance: float = 0.005,
    ) -> np.ndarray:
        """Arm joints (rad) that put the tool frame at ``X_WG`` (within the
        tolerances, m and rad), within joint limits, with the fingertips and hand
        at least ``table_clearance`` (m) above the table plane z = 0; closest to
        ``q_nominal`` (default: the seed). Raises ``IkError`` when none is found."""
        ik = InverseKinematics(self.plant, with_joint_limits=True)
        q = ik.q()
        prog = ik.get_mutable_prog()
        p = X_WG.translation()
        tol = np.full(3, position_tolerance)
        ik.AddPositionConstraint(self.tool, np.zeros(3), self.plant.world_frame(), p - tol, p + tol)
        ik.AddOrientationConstraint(
            self.plant.world_frame(), X_WG.rotation(), self.tool,
            RigidTransform().rotation(), angle_tolerance,
        )
        for body, points in CLEARANCE_POINTS.items():
            frame = self.plant.GetFrameByName(body, self.model)
            for p_BQ in points:
                ik.AddPositionConstraint(
                    frame, np.asarray(p_BQ, float), self.plant.world_frame(),
                    [-np.inf, -np.inf, table_clearance], [np.inf, np.inf, np.inf],
                )
        prog.AddBoundingBoxConstraint(self.finger_q, self.finger_q, q[7:])
        nominal = self._full(q_seed if q_nominal is None else q_nominal)
        prog.AddQuadraticErrorCost(np.eye(9), nominal, q)
        prog.SetInitialGuess(q, self._full(q_seed))
        result = Solve(prog)
        if not result.is_success():
            raise IkError(
                f"no IK solution for tool position {np.round(p, 3).tolist()} m "
                f"({result.get_solver_id().name()}: {result.get_solution_result()})"
            )
        return result.GetSolution(q)[:7]
