"""The paper's optimiser of eq. (1), re-implemented with torch for comparison
(optional extra: ``pip install 'orion_drake[torch]'``).

As the authors' lietorch code: one quaternion and translation per step,
quaternions initialised at random, a rotation-only stage (centred keypoints)
then a joint stage, ``steps`` Adam iterations each. The default policy uses
``trajectory_optimization.optimize_motion`` (Drake); ``benchmarks.optimizer``
compares the two.
"""

from __future__ import annotations

import time

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RotationMatrix

from orion_drake.errors import OrionError
from orion_drake.policy.trajectory_optimization import ObjectMotion, eq1_residual


def _torch():
    try:
        import torch
    except ImportError:
        raise OrionError("the torch reference optimiser needs torch: "
                         "pip install 'orion_drake[torch]'") from None
    return torch


def torch_optimize_motion(P: np.ndarray, weights: np.ndarray | None = None,
                          steps: tuple[int, int] = (200, 200), lr: float = 0.05,
                          seed: int = 0) -> ObjectMotion:
    """eq. (1) by gradient descent: ``P`` (T, K, 3) keypoints, ``weights`` (T, K)."""
    torch = _torch()
    torch.manual_seed(seed)
    P = np.asarray(P, float)
    T, K, _ = P.shape
    w = np.ones((T, K)) if weights is None else np.asarray(weights, float)
    t0 = time.perf_counter()
    p0 = torch.tensor(P[0], dtype=torch.float64)
    pt = torch.tensor(P, dtype=torch.float64)
    wt = torch.tensor(w, dtype=torch.float64)

    def rotations(q):
        q = q / q.norm(dim=1, keepdim=True)
        a, b, c, d = q.unbind(1)
        return torch.stack([
            a * a + b * b - c * c - d * d, 2 * (b * c - a * d), 2 * (b * d + a * c),
            2 * (b * c + a * d), a * a - b * b + c * c - d * d, 2 * (c * d - a * b),
            2 * (b * d - a * c), 2 * (c * d + a * b), a * a - b * b - c * c + d * d,
        ], dim=1).reshape(-1, 3, 3)

    q = torch.randn(T, 4, dtype=torch.float64).requires_grad_(True)
    c0 = (wt[:, :, None] * p0[None]).sum(1) / wt.sum(1, keepdim=True)        # (T, 3)
    ct = (wt[:, :, None] * pt).sum(1) / wt.sum(1, keepdim=True)
    a0 = p0[None] - c0[:, None]
    at = pt - ct[:, None]
    opt = torch.optim.Adam([q], lr=lr)
    for _ in range(steps[0]):  # Rotation only, on centred keypoints.
        opt.zero_grad()
        loss = (wt * ((a0 @ rotations(q).transpose(1, 2) - at) ** 2).sum(2)).sum()
        loss.backward()
        opt.step()
    with torch.no_grad():
        t_init = ct - (rotations(q) @ c0[:, :, None])[:, :, 0]
    tr = t_init.clone().requires_grad_(True)
    opt = torch.optim.Adam([q, tr], lr=lr * 0.2)
    for _ in range(steps[1]):  # Rotation and translation together.
        opt.zero_grad()
        moved = p0[None] @ rotations(q).transpose(1, 2) + tr[:, None]
        loss = (wt * ((moved - pt) ** 2).sum(2)).sum()
        loss.backward()
        opt.step()
    qn = (q / q.norm(dim=1, keepdim=True)).detach().numpy()
    tn = tr.detach().numpy()
    transforms = [RigidTransform(RotationMatrix(Quaternion(qn[t])), tn[t]) for t in range(T)]
    return ObjectMotion(transforms, eq1_residual(P, transforms, w), "torch-adam",
                        time.perf_counter() - t0, True)
