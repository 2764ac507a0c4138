"""The kinematic trajectory optimisation of ORION, eq. (1): the SE(3)
sequence T_t that best carries the target's keypoints from the first step
to each step t of the warped trajectory,

    min_{T_1..T_n}  sum_t sum_k  w_tk | R_t p_0k + t_t - p_tk |^2,

solved as one Drake ``MathematicalProgram`` (a quaternion q_t with |q_t| = 1
and a translation per step; this replaces the authors' lietorch optimiser),
warm-started from the closed-form per-step optimum (weighted Kabsch).

With the keypoints centred on their weighted centroid the cost of a step is
W |t_t - c_t|^2 - 2 q_t^T N_t q_t + const (Horn's quaternion form; exact on
the unit sphere), a quadratic cost under quadratic equality constraints.
"""

from __future__ import annotations

import dataclasses as dc
import time

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.solvers import MathematicalProgram, Solve

from orion_drake.errors import OrionError
from orion_drake.geometry import kabsch

@dc.dataclass
class ObjectMotion:
    """The optimised motion of the target: ``X_t`` (T,) RigidTransforms that map
    the keypoints' first-step positions to step t (all in W)."""

    transforms: list[RigidTransform]
    residual: float
    """eq. (1) cost at the solution, m^2."""
    solver: str
    solve_time_s: float
    success: bool


def keypoint_weights(visible: np.ndarray | None, shape: tuple[int, int],
                     hidden_weight: float = 0.1) -> np.ndarray:
    """(T, K) weights: 1 where seen, ``hidden_weight`` where not (the position
    there is the tracker's rigid prediction)."""
    if visible is None:
        return np.ones(shape)
    return np.where(np.asarray(visible, bool), 1.0, hidden_weight)


def eq1_residual(P: np.ndarray, transforms: list[RigidTransform], weights: np.ndarray) -> float:
    """sum_t sum_k w_tk |X_t p_0k - p_tk|^2 (m^2)."""
    total = 0.0
    for t, X in enumerate(transforms):
        moved = X.multiply(P[0].T).T
        total += float(np.sum(weights[t] * np.sum((moved - P[t]) ** 2, axis=1)))
    return total


def closed_form_motion(P: np.ndarray, weights: np.ndarray) -> list[RigidTransform]:
    """The per-step optimum of eq. (1): weighted Kabsch of p_0 onto p_t."""
    return [kabsch(P[0], P[t], weights[t]) for t in range(len(P))]


def _horn_matrix(M: np.ndarray) -> np.ndarray:
    """N (4, 4) with q^T N q = trace(R(q) M) for unit quaternions q = (w, x, y, z)."""
    def f(q):
        q = np.asarray(q, float)
        w, x, y, z = q
        R = np.array([
            [w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z]])
        return float(np.trace(R @ M))

    E = np.eye(4)
    N = np.zeros((4, 4))
    for i in range(4):
        N[i, i] = f(E[i])
    for i in range(4):
        for j in range(i + 1, 4):
            N[i, j] = N[j, i] = 0.5 * (f(E[i] + E[j]) - N[i, i] - N[j, j])
    return N


def optimize_motion(P: np.ndarray, weights: np.ndarray | None = None) -> ObjectMotion:
    """Solves eq. (1) for the keypoint trajectory ``P`` (T, K, 3) with
    ``weights`` (T, K) (default all 1)."""
    P = np.asarray(P, float)
    if P.ndim != 3 or P.shape[2] != 3 or P.shape[1] < 3:
        raise OrionError(f"eq. (1) needs (T, K >= 3, 3) keypoints, got {P.shape}")
    T, K, _ = P.shape
    w = np.ones((T, K)) if weights is None else np.asarray(weights, float)
    t0 = time.perf_counter()
    warm = closed_form_motion(P, w)
    prog = MathematicalProgram()
    qs, ts = [], []
    for t in range(T):
        q = prog.NewContinuousVariables(4, f"q{t}")
        p = prog.NewContinuousVariables(3, f"t{t}")
        wt = w[t] / w[t].sum()
        W = float(w[t].sum())
        c0 = wt @ P[0]
        ct = wt @ P[t]
        A = P[0] - c0
        B = P[t] - ct
        M = (A * w[t][:, None]).T @ B  # sum_k w p_0k p_tk^T (centred)
        N = _horn_matrix(M)
        # W |t - (c_t - R c_0)|^2 is written on the centred keypoints: the
        # translation of the centred problem is tau = t + R c0 - c_t; with
        # tau as the variable the cost separates: W |tau|^2 - 2 q^T N q.
        prog.AddQuadraticCost(2 * W * np.eye(3), np.zeros(3), p, is_convex=True)
        prog.AddQuadraticCost(-4.0 * N, np.zeros(4), q, is_convex=False)
        prog.AddQuadraticConstraint(2.0 * np.eye(4), np.zeros(4), 1.0, 1.0, q)  # |q|^2 = 1
        X = warm[t]
        qw = X.rotation().ToQuaternion().wxyz()
        prog.SetInitialGuess(q, qw)
        prog.SetInitialGuess(p, np.zeros(3))
        qs.append(q)
        ts.append((p, c0, ct))
    result = Solve(prog)
    transforms = []
    for t in range(T):
        qv = result.GetSolution(qs[t])
        qv = qv / np.linalg.norm(qv)
        R = RotationMatrix(Quaternion(qv))
        tau = result.GetSolution(ts[t][0])
        _, c0, ct = ts[t]
        transforms.append(RigidTransform(R, tau - R.matrix() @ c0 + ct))
    elapsed = time.perf_counter() - t0
    return ObjectMotion(transforms, eq1_residual(P, transforms, w),
                        result.get_solver_id().name(), elapsed, bool(result.is_success()))
