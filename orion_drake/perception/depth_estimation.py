"""Monocular depth networks as a plug-in: a depth estimator turns an RGB-only
demonstration into an RGB-D one, which plan generation then treats as it
treats a depth camera's (``PlanConfig.depth_estimator``; ``plan
--depth-estimator NAME``).

No estimator ships: none can be downloaded here, and the default RGB-only
path (``planning.monocular``) needs none. Register one with
``register_depth_estimator("depth_anything", factory)``, where ``factory()``
returns an object with ``estimate(rgb, K) -> depth``: (H, W, 3) uint8 RGB and
the (3, 3) intrinsics in, (H, W) float32 metric depth out (m along the
camera's z axis, 0 where it has none). An estimator of relative depth must
scale it to metres itself (for instance with the table plane).
"""

from __future__ import annotations

from typing import Callable, Protocol

import numpy as np

from orion_drake.errors import OrionError
from orion_drake.video import Demo


class DepthEstimator(Protocol):
    def estimate(self, rgb: np.ndarray, K: np.ndarray) -> np.ndarray:
        """(H, W) float32 metric depth (m, 0: none) of one (H, W, 3) uint8 RGB frame."""
        ...


DEPTH_ESTIMATORS: dict[str, Callable[[], DepthEstimator]] = {}
"""Depth estimator back-ends by name."""


def register_depth_estimator(name: str, factory: Callable[[], DepthEstimator]) -> None:
    """Makes ``factory`` (no arguments -> a ``DepthEstimator``) available as
    ``PlanConfig(depth_estimator=name)``."""
    DEPTH_ESTIMATORS[name] = factory


def depth_estimator_factory(name: str) -> Callable[[], DepthEstimator]:
    """The factory of the back-end ``name``: registered in this process,
    or installed by a package under the entry-point group
    ``orion_drake.depth_estimators`` (what ``plan --depth-estimator`` finds);
    one ``OrionError`` for an unknown name."""
    if name not in DEPTH_ESTIMATORS:
        from importlib.metadata import entry_points

        for point in entry_points(group="orion_drake.depth_estimators"):
            if point.name == name:
                DEPTH_ESTIMATORS[name] = point.load()
    try:
        return DEPTH_ESTIMATORS[name]
    except KeyError:
        known = ", ".join(DEPTH_ESTIMATORS) or "none registered"
        raise OrionError(f"unknown depth estimator '{name}' (known: {known}; "
                         "orion_drake.perception.depth_estimation.register_depth_estimator adds one)") from None


def get_depth_estimator(name: str) -> DepthEstimator:
    """A new estimator of the back-end ``name`` (``depth_estimator_factory``)."""
    return depth_estimator_factory(name)()


class EstimatedDepthDemo(Demo):
    """An RGB-only demo seen with a depth estimator's depth (one estimate per
    frame, kept once made)."""

    def __init__(self, demo: Demo, estimator: DepthEstimator, name: str):
        self.__dict__.update(demo.__dict__)
        self._estimator = estimator
        self.estimator_name = name
        self._estimates: dict[int, np.ndarray] = {}

    @property
    def has_depth(self) -> bool:
        return True

    def depth(self, i: int) -> np.ndarray:
        i = self._check_index(i)
        if i not in self._estimates:
            depth = np.asarray(self._estimator.estimate(self.rgb(i), self.camera.K), np.float32)
            if depth.shape != (self.camera.height, self.camera.width):
                raise OrionError(f"depth estimator '{self.estimator_name}': a {depth.shape} depth map "
                                 f"for a {self.camera.width}x{self.camera.height} frame")
            if not np.isfinite(depth).all() or (depth < 0).any():
                raise OrionError(f"depth estimator '{self.estimator_name}': depth must be finite "
                                 "and not negative (0 where there is none)")
            self._estimates[i] = depth
        return self._estimates[i]
