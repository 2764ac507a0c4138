"""The policy's perception front-end on hand-made clouds: a fragment seen
apart from its object (a mug's handle) is joined to it; what stands in a
slot, is held above something or stands on the table stays apart."""

import numpy as np

from orion_drake.policy.config import PerceptionConfig
from orion_drake.policy.scene import ObservedObject, attach_fragments


def _object(points: np.ndarray, shade: float = 0.5) -> ObservedObject:
    points = np.asarray(points, float)
    return ObservedObject(points, np.full((len(points), 3), shade), np.zeros((4, 4), bool))


def _grid(x: tuple[float, float], y: tuple[float, float], z: tuple[float, float],
          step: float = 0.004) -> np.ndarray:
    """Points (m) filling a box x, y, z ranges (W) on a ``step`` grid."""
    axes = [np.arange(lo, hi + 1e-9, step) for lo, hi in (x, y, z)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)


def _mug_body() -> np.ndarray:
    """The front half of a cylinder of radius 3.3 cm, 9 cm tall, at x = 0.5 m."""
    a = np.linspace(-np.pi / 2, np.pi / 2, 40)
    return np.vstack([np.c_[0.5 + 0.033 * np.cos(a), 0.033 * np.sin(a), np.full_like(a, z)]
                      for z in np.arange(0.0, 0.09, 0.004)])


def test_a_handle_seen_apart_joins_the_mug():
    body = _mug_body()
    handle = _grid((0.545, 0.553), (-0.004, 0.004), (0.025, 0.07))  # 1.2 cm beside it, lifted
    objects = attach_fragments([_object(handle), _object(body), _object(_grid((0.7, 0.76),
                                (0.1, 0.16), (0.0, 0.1)))])
    assert len(objects) == 2
    mug = max(objects, key=lambda o: np.ptp(o.points_W[:, 0]) if o.points_W[:, 0].min() < 0.6 else 0)
    assert len(mug.points_W) == len(body) + len(handle) and len(mug.colors) == len(mug.points_W)


def test_what_stands_held_or_in_a_slot_stays_apart():
    body = _mug_body()
    config = PerceptionConfig()
    # A small box standing on the table beside the mug: it reaches the table.
    standing = _grid((0.545, 0.553), (-0.004, 0.004), (0.0, 0.07))
    assert len(attach_fragments([_object(standing), _object(body)], config)) == 2
    # A block held beside the mug's rim, above its top.
    held = _grid((0.545, 0.553), (-0.004, 0.004), (0.095, 0.12))
    assert len(attach_fragments([_object(held), _object(body)], config)) == 2
    assert len(attach_fragments([_object(held), _object(body)],
                                PerceptionConfig(fragment_top_margin=1.0))) == 1
    # A block in a boat's slot, its base hidden by the slot's walls (1 cm from
    # it, below their top): inside the boat's footprint.
    boat = np.vstack([_grid((0.4, 0.6), (-0.06, 0.06), (0.04, 0.04)),
                      _grid((0.4, 0.6), (-0.06, -0.06), (0.0, 0.04)),
                      _grid((0.4, 0.6), (0.06, 0.06), (0.0, 0.04)),
                      _grid((0.47, 0.53), (-0.02, -0.02), (0.04, 0.08)),
                      _grid((0.47, 0.53), (0.02, 0.02), (0.04, 0.08))])
    block = _grid((0.49, 0.51), (-0.01, 0.01), (0.05, 0.075))
    assert len(attach_fragments([_object(block), _object(boat)], config)) == 2
    beside = block + [0.0, 0.08, -0.03]   # the same block beside the hull, lifted
    assert len(attach_fragments([_object(beside), _object(boat)], config)) == 1
    # Too far away, or too large a part, it is an object of its own.
    far = _grid((0.56, 0.568), (-0.004, 0.004), (0.025, 0.07))
    assert len(attach_fragments([_object(far), _object(body)], config)) == 2
    handle = _grid((0.545, 0.553), (-0.004, 0.004), (0.025, 0.07))
    assert len(attach_fragments([_object(handle), _object(body)],
                                PerceptionConfig(fragment_fraction=0.01))) == 2
