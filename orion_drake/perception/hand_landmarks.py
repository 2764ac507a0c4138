"""Hand landmarks from a learned detector: 21 points per hand in the image
and in metres, the grasp's contact point between thumb and index tips, the
grip's aperture, and the hand's metric position in the camera frame (PnP of
the metric landmarks on the image ones: a depth anchor in an RGB-only video).

The landmark order is MediaPipe's hand model's: 0 the wrist; 1-4 the thumb
(4 its tip); 5-8 the index finger (5 its knuckle, 8 its tip); 9-12 the
middle finger; 13-16 the ring finger; 17-20 the little finger.

The default back-end is MediaPipe Hands (``mediapipe==0.10.14``, the
``[hands]`` extra: its palm detector and landmark model ship inside the
wheel and run offline on the CPU). Other back-ends register with
``register_hand_detector``. Without one, ``make_hand_detector("auto")``
returns None and the planner keeps its skin-colour hand
(``perception.hands``).
"""

from __future__ import annotations

import dataclasses as dc
import inspect
import os
from typing import Callable, Protocol

import cv2
import numpy as np

from orion_drake.errors import OrionError

WRIST, THUMB_TIP, INDEX_MCP, INDEX_TIP, MIDDLE_MCP = 0, 4, 5, 8, 9
"""Indices of the landmarks used here (MediaPipe's order)."""
NUM_LANDMARKS = 21


@dc.dataclass(frozen=True)
class HandLandmarks:
    """One hand in one image."""

    uv: np.ndarray
    """(21, 2) landmark pixels (u right, v down), px."""
    p_H: np.ndarray
    """(21, 3) metric landmarks in the detector's hand frame H (origin near
    the hand's centre; its rotation in the camera frame comes from
    ``pose_in_camera``), m."""
    score: float
    """The detector's confidence that this is a hand, in [0, 1]."""
    handedness: str = ""
    """'Left' or 'Right' as the detector labels it ('' when unknown)."""

    def contact_uv(self) -> np.ndarray:
        """(2,) the pixel midway between the thumb and index tips: where a
        pinch grasp touches the object, px."""
        return 0.5 * (self.uv[THUMB_TIP] + self.uv[INDEX_TIP])

    def aperture(self) -> float:
        """The distance between the thumb and index tips, m."""
        return float(np.linalg.norm(self.p_H[THUMB_TIP] - self.p_H[INDEX_TIP]))

    def palm_length(self) -> float:
        """The distance from the wrist to the middle finger's knuckle, m
        (about 8-10 cm on an adult hand)."""
        return float(np.linalg.norm(self.p_H[MIDDLE_MCP] - self.p_H[WRIST]))

    def pose_in_camera(self, K: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """(R_CH 3x3, p_CH (3,) m) of the hand frame H in the camera frame C,
        by PnP of the metric landmarks on their pixels with intrinsics K
        (3x3); None when PnP fails or puts the hand behind the camera."""
        ok, rvec, tvec = cv2.solvePnP(self.p_H.astype(np.float64), self.uv.astype(np.float64),
                                      np.asarray(K, np.float64), None, flags=cv2.SOLVEPNP_SQPNP)
        if not ok or tvec[2, 0] <= 0:
            return None
        R, _ = cv2.Rodrigues(rvec)
        return R, tvec[:, 0]

    def landmarks_in_camera(self, K: np.ndarray) -> np.ndarray | None:
        """(21, 3) the landmarks in the camera frame, m (PnP), or None."""
        pose = self.pose_in_camera(K)
        if pose is None:
            return None
        R, p = pose
        return self.p_H @ R.T + p


class HandDetector(Protocol):
    """Finds hands in the frames of one video, in order (a detector may
    track a hand from one frame to the next)."""

    def detect(self, rgb: np.ndarray) -> list[HandLandmarks]:
        """The hands in one (H, W, 3) uint8 RGB frame, the likeliest first."""
        ...

    def close(self) -> None:
        ...


class MediaPipeHandDetector:
    """MediaPipe Hands (its legacy ``solutions.hands`` API), on the CPU, with
    the models its wheel ships."""

    def __init__(self, max_hands: int = 2, min_detection_confidence: float = 0.5,
                 min_tracking_confidence: float = 0.5, model_complexity: int = 1,
                 static: bool = False):
        """``static``: every frame searched afresh (frames not in sequence);
        else a hand found is tracked into the next frame."""
        # MediaPipe's C++ side logs a warning line per graph it builds.
        os.environ.setdefault("GLOG_minloglevel", "2")
        try:
            from mediapipe.python.solutions import hands
        except ImportError as e:
            raise OrionError("the MediaPipe hand detector needs mediapipe: pip install -e "
                             "'.[hands]' && pip install --no-deps mediapipe==0.10.14 "
                             f"(see the README) ({e})") from None
        self._hands = hands.Hands(static_image_mode=static, max_num_hands=max_hands,
                                  model_complexity=model_complexity,
                                  min_detection_confidence=min_detection_confidence,
                                  min_tracking_confidence=min_tracking_confidence)

    def detect(self, rgb: np.ndarray) -> list[HandLandmarks]:
        rgb = np.ascontiguousarray(rgb[..., :3], dtype=np.uint8)
        H, W = rgb.shape[:2]
        result = self._hands.process(rgb)
        if not result.multi_hand_landmarks:
            return []
        out = []
        worlds = result.multi_hand_world_landmarks or [None] * len(result.multi_hand_landmarks)
        labels = result.multi_handedness or [None] * len(result.multi_hand_landmarks)
        for image, world, label in zip(result.multi_hand_landmarks, worlds, labels):
            uv = np.array([[p.x * W, p.y * H] for p in image.landmark], float)
            p_H = np.array([[p.x, p.y, p.z] for p in world.landmark], float) if world is not None \
                else np.full((NUM_LANDMARKS, 3), np.nan)
            score, side = (label.classification[0].score, label.classification[0].label) \
                if label is not None else (1.0, "")
            out.append(HandLandmarks(uv, p_H, float(score), str(side)))
        return sorted(out, key=lambda h: -h.score)

    def close(self) -> None:
        self._hands.close()


HAND_DETECTORS: dict[str, Callable[[], HandDetector]] = {"mediapipe": MediaPipeHandDetector}
"""Hand detector back-ends by name."""


def register_hand_detector(name: str, factory: Callable[[], HandDetector]) -> None:
    """Makes ``factory`` (no arguments -> a ``HandDetector``) available as
    ``make_hand_detector(name)``."""
    if not name or name in ("auto", "skin"):
        raise OrionError(f"hand detector name {name!r} is reserved")
    HAND_DETECTORS[name] = factory


def mediapipe_available() -> bool:
    """Whether MediaPipe's hand solution can be imported here."""
    try:
        from mediapipe.python.solutions import hands  # noqa: F401
    except ImportError:
        return False
    return True


def make_hand_detector(name: str = "auto", static: bool = False) -> HandDetector | None:
    """A new detector: ``auto`` (MediaPipe when installed, else None),
    ``skin`` (None: the skin-colour hand of ``perception.hands``), or a
    registered name. ``static``: for frames that are not in sequence (a
    registered factory that takes no ``static`` argument is called without)."""
    if name == "skin":
        return None
    if name == "auto":
        return MediaPipeHandDetector(static=static) if mediapipe_available() else None
    if name not in HAND_DETECTORS:
        raise OrionError(f"unknown hand detector '{name}' (known: auto, skin, "
                         f"{', '.join(HAND_DETECTORS)})")
    factory = HAND_DETECTORS[name]
    takes_static = "static" in inspect.signature(factory).parameters
    return factory(static=static) if takes_static else factory()
