"""``RgbdSensorModel``: a real camera's measurement errors between the
renderer and whoever reads the camera (``orion_drake.sensors`` has the models
and their sources).

Inputs
  ``rgb_image_ideal``    ImageRgba8U, the renderer's colour image.
  ``depth_image_ideal``  ImageDepth32F, m, the renderer's depth image.
  ``label_image``        ImageLabel16I: which pixels show the robot (motion blur).
  ``panda.state``        [q (7), v (7)] of the arm, rad, rad/s (motion blur).
Outputs
  ``rgb_image``          ImageRgba8U as measured.
  ``depth_image``        ImageDepth32F as measured, m (0: no depth).

Each output is computed when pulled, from a random stream of the config's
seed and the context's time: the same trial measures the same images.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageLabel16I, ImageRgba8U

from orion_drake.sensors import (
    SensorModelConfig,
    luminance,
    measure_colour,
    measure_depth,
    noise_rng,
)

ARM_LEVER_M = 0.6
"""Distance from the arm's joints to its hand used to turn joint speed into
the hand's speed (m): the blur of the robot's pixels."""
ROBOT_RANGE_M = 1.0
"""The robot's typical range from the camera, m (blur in pixels)."""


class RgbdSensorModel(LeafSystem):
    def __init__(self, config: SensorModelConfig, K: np.ndarray, width: int, height: int,
                 robot_labels: list[int]):
        """``K``: the colour camera's intrinsics (px) of images ``width`` x
        ``height``; ``robot_labels``: the label image values of the robot's bodies."""
        super().__init__()
        self._config = config
        self._K = np.asarray(K, float)
        self._robot_labels = np.asarray(sorted(robot_labels), int)
        self._rgb_in = self.DeclareAbstractInputPort(
            "rgb_image_ideal", AbstractValue.Make(ImageRgba8U(width, height)))
        self._depth_in = self.DeclareAbstractInputPort(
            "depth_image_ideal", AbstractValue.Make(ImageDepth32F(width, height)))
        self._label_in = self.DeclareAbstractInputPort(
            "label_image", AbstractValue.Make(ImageLabel16I(width, height)))
        self._state_in = self.DeclareVectorInputPort("panda.state", 14)
        self.DeclareAbstractOutputPort(
            "rgb_image", lambda: AbstractValue.Make(ImageRgba8U(width, height)), self._calc_rgb)
        self.DeclareAbstractOutputPort(
            "depth_image", lambda: AbstractValue.Make(ImageDepth32F(width, height)),
            self._calc_depth)

    def _rng(self, context, stream: int) -> np.random.Generator:
        return noise_rng(self._config.seed * 2 + stream, context.get_time())

    def _calc_rgb(self, context, output) -> None:
        ideal = self._rgb_in.Eval(context)
        colour = self._config.colour
        image = output.get_mutable_value()
        image.resize(ideal.width(), ideal.height())
        if colour is None:
            image.mutable_data[:] = ideal.data
            return
        labels = self._label_in.Eval(context).data[..., 0]
        robot = np.isin(labels, self._robot_labels)
        speed = ARM_LEVER_M * float(np.linalg.norm(self._state_in.Eval(context)[7:]))
        blur_px = speed * colour.exposure_s * self._K[0, 0] / ROBOT_RANGE_M
        rgb = measure_colour(ideal.data[..., :3], colour, self._rng(context, 0), robot, blur_px)
        image.mutable_data[..., :3] = rgb
        image.mutable_data[..., 3] = ideal.data[..., 3]

    def _calc_depth(self, context, output) -> None:
        ideal = self._depth_in.Eval(context)
        image = output.get_mutable_value()
        image.resize(ideal.width(), ideal.height())
        if self._config.depth is None:
            image.mutable_data[:] = ideal.data
            return
        lum = luminance(self._rgb_in.Eval(context).data)
        depth = measure_depth(ideal.data[..., 0], lum, self._K, self._config.depth,
                              self._rng(context, 1))
        image.mutable_data[..., 0] = depth
