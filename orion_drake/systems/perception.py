"""``OrionPerception``: the policy's perception front-end as a Drake system.

Inputs
  ``camera0.rgb_image``    ImageRgba8U of the robot camera.
  ``camera0.depth_image``  ImageDepth32F, m.
  ``camera0.X_WC``         RigidTransform of the camera in the world (calibrated).
  ``panda.state``          [q (7), v (7)]: to mask the robot out of the depth image.
  ``hand.state``           [w, dw/dt]: finger opening, m (the grasp node's grip).
  ``camera0.label_image``  ImageLabel16I, only with ``objects="oracle"`` (an ablation).
  ``object_memory``        optional: plan object id -> where the policy last knew
                           it to be (W, m), from the sequencer; a prior of the
                           correspondence (``CorrespondenceConfig.memory_weight``).
Output
  ``observed_oog``         ``policy.scene.SceneObservation``: the scene's OOG
                           with the plan's object ids.

The output is computed when pulled (the sequencer pulls it when it decides),
so the camera renders only then.
"""

from __future__ import annotations

import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageLabel16I, ImageRgba8U

from orion_drake.errors import OrionError
from orion_drake.oog import ManipulationPlan
from orion_drake.policy.ik import PandaKinematics
from orion_drake.policy.scene import (
    SceneObservation,
    gripper_fits,
    observed_oog,
    oracle_objects,
    propose_objects,
    registration_fit,
    robot_pixels,
)
from orion_drake.policy.config import OrionPolicyConfig
from orion_drake.policy.measured_view import level_to_table, measured_view
from orion_drake.policy.self_calibration import RobotSurface, self_calibrate
from orion_drake.policy.step_planning import registration_setting

PERCEPTION_BACKENDS = ("default", "oracle")


class OrionPerception(LeafSystem):
    def __init__(self, plan: ManipulationPlan, K: np.ndarray, kinematics: PandaKinematics,
                 objects: str = "default", label_names: dict[int, str] | None = None,
                 camera: str = "camera0", config: OrionPolicyConfig | None = None):
        """``config``: the policy's settings (perception, correspondence, and
        the registration that decides contested correspondences)."""
        super().__init__()
        if objects not in PERCEPTION_BACKENDS:
            raise OrionError(f"unknown perception '{objects}' (known: {', '.join(PERCEPTION_BACKENDS)})")
        if objects == "oracle" and not label_names:
            raise OrionError("oracle perception needs the label -> object name map")
        self._plan = plan
        self._K = np.asarray(K, float)
        self._kin = kinematics
        self._objects = objects
        self._label_names = label_names or {}
        self._config = config or OrionPolicyConfig()
        self._surface = RobotSurface(kinematics.X_WBase, kinematics.finger_q)
        self._rgb = self.DeclareAbstractInputPort(f"{camera}.rgb_image", AbstractValue.Make(ImageRgba8U()))
        self._depth = self.DeclareAbstractInputPort(f"{camera}.depth_image",
                                                    AbstractValue.Make(ImageDepth32F()))
        self._X_WC = self.DeclareAbstractInputPort(f"{camera}.X_WC", AbstractValue.Make(RigidTransform()))
        self._robot = self.DeclareVectorInputPort("panda.state", 14)
        self._hand = self.DeclareVectorInputPort("hand.state", 2)
        self._label = None
        if objects == "oracle":
            self._label = self.DeclareAbstractInputPort(f"{camera}.label_image",
                                                        AbstractValue.Make(ImageLabel16I()))
        self._memory = self.DeclareAbstractInputPort("object_memory", AbstractValue.Make({}))
        self.DeclareAbstractOutputPort("observed_oog",
                                       lambda: AbstractValue.Make(SceneObservation.empty()),
                                       self._calc)

    def _calc(self, context, output):
        t0 = time.perf_counter()
        rgb = np.asarray(self._rgb.Eval(context).data)[..., :3].copy()
        depth = np.asarray(self._depth.Eval(context).data)[..., 0].copy()
        X_WC = self._X_WC.Eval(context)
        q = self._robot.Eval(context)[:7]
        t_render = time.perf_counter() - t0
        cfg = self._config
        exclude = robot_pixels(np.nan_to_num(depth, posinf=0.0), self._K, X_WC,
                               self._kin.link_origins(q), cfg.perception.robot_radius,
                               cfg.perception.robot_base_radius)
        measured = measured_view(depth, self._K, X_WC, exclude, cfg.perception, cfg.seed)
        calibration = None
        if cfg.perception.self_calibration:
            calibration = self_calibrate(measured.depth, self._K, measured.X_WC, exclude,
                                         self._surface, q, cfg.perception, measured.table_noise)
            if calibration.applied:
                level = level_to_table(measured.depth, self._K, calibration.X_WC, exclude,
                                       cfg.perception, cfg.seed)
                measured.X_WC, measured.replaned = level.X_WC, True
        if measured.filtered or measured.replaned:
            depth, X_WC = measured.depth, measured.X_WC
        if self._objects == "oracle":
            label = np.asarray(self._label.Eval(context).data)[..., 0]
            objects = oracle_objects(rgb, depth, label, self._K, X_WC, self._label_names,
                                     cfg.perception)
        else:
            objects = propose_objects(rgb, depth, self._K, X_WC, exclude, cfg.seed,
                                      cfg.perception, measured.min_height)
        closed = float(self._hand.Eval(context)[0]) < cfg.perception.grip_closed_width
        view = SceneObservation(None, [], {}, [], depth=depth, K=self._K, X_WC=X_WC)
        fit = None
        # A plan lifted from an RGB-only video has shape proxies, not the
        # objects' surfaces: registration cannot tell its objects apart.
        if cfg.correspondence.by_registration and self._objects != "oracle" and self._plan.lift is None:
            fit = registration_fit(*registration_setting(self._plan, view, cfg))
        memory = self._memory.Eval(context) if self._memory.HasValue(context) else None
        scene: SceneObservation = observed_oog(
            self._plan, objects, closed, use_names=self._objects == "oracle", fit_score=fit,
            memory=memory or None, view=view, config=cfg.perception,
            correspondence_config=cfg.correspondence,
            graspable=gripper_fits(cfg.motion.grasp, cfg.seed) if self._objects != "oracle" else None)
        scene.timings_s = {"render": t_render, "perception": time.perf_counter() - t0 - t_render}
        scene.measured = measured.to_json()
        if calibration is not None:
            scene.measured["self_calibration"] = calibration.to_json()
        output.set_value(scene)
