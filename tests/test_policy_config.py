"""The policy's settings from YAML: the shipped defaults, partial files, bad
files, and a changed setting that reaches the built policy."""

import subprocess
import sys

import numpy as np
import pytest
from pydrake.math import RigidTransform

from orion_drake.errors import OrionError
from orion_drake.policy import placement as pl
from orion_drake.policy.config import (
    OrionPolicyConfig,
    load_policy_config,
    policy_config_from_yaml,
    policy_config_to_yaml,
    shipped_policy_config_path,
)


def test_the_shipped_file_holds_the_defaults():
    assert load_policy_config(shipped_policy_config_path()) == OrionPolicyConfig()
    assert policy_config_from_yaml(policy_config_to_yaml(OrionPolicyConfig())) == OrionPolicyConfig()


def test_a_file_names_only_what_it_changes(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("motion: {carry_speed: 0.05}\n"
                    "placement:\n  rules: [!SupportFloor {}, !FinalLift {height: 0.01}]\n")
    config = load_policy_config(path)
    assert config.motion.carry_speed == 0.05
    assert config.motion.grasp_speed == OrionPolicyConfig().motion.grasp_speed
    assert config.placement.rules == [pl.SupportFloor(), pl.FinalLift(0.01)]
    assert config.registration == OrionPolicyConfig().registration


@pytest.mark.parametrize("text", ["motion: {carry_sped: 0.05}\n", "motion: {carry_speed: fast}\n",
                                  "placement: {rules: [!NoSuchRule {}]}\n", "motion: [\n",
                                  "registration: {voxel: .nan}\n",
                                  "placement: {rules: [!FinalLift {height: .inf}]}\n"])
def test_a_bad_file_is_one_error_naming_it(tmp_path, text):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(OrionError) as e:
        load_policy_config(path)
    assert str(path) in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(OrionError, match="no such policy config"):
        load_policy_config(tmp_path / "missing.yaml")


def test_run_refuses_a_bad_policy_config_with_exit_2(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("warping: {rotaton: false}\n")
    proc = subprocess.run([sys.executable, "-m", "orion_drake.run", "--policy-config", str(path),
                           "--no-record", "--no-progress"], capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stderr.startswith("error: ") and str(path) in proc.stderr
    assert "Traceback" not in proc.stderr


def _lifted_release(policy) -> float:
    """The release pose's height (m) the policy's trajectory optimiser plans
    for a synthetic box carried 30 cm and set down on the table."""
    from orion_drake.oog import Step
    from orion_drake.policy.registration import Registration
    from orion_drake.policy.step_planning import WarpedStep, WarpResult

    rng = np.random.default_rng(0)
    half = np.array([0.02, 0.02, 0.03])
    box = rng.uniform(-1, 1, (800, 3)) * half + [0.45, 0.15, 0.03]
    keypoints = box[rng.choice(len(box), 20, replace=False)]
    s = np.linspace(0, 1, 30)[:, None, None]
    path = keypoints + s * [0.0, -0.3, 0.0] + np.array([0, 0, 0.1]) * np.sin(np.pi * s)
    fit = Registration(RigidTransform(), 1.0, 0.001, "test", 0.0, 1.0, 1, [])
    warped = WarpedStep(Step("box", "table", 0, 29, "closed"), path, np.ones(path.shape[:2]),
                        fit, None, None, box, box)
    optimizer = policy.GetSubsystemByName("trajectory_optimizer")
    context = optimizer.CreateDefaultContext()
    q_home = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])
    optimizer.GetInputPort("warped_step").FixValue(context, WarpResult(warped))
    optimizer.GetInputPort("panda.state").FixValue(context, np.r_[q_home, np.zeros(7)])
    result = optimizer.GetOutputPort("step_plan").Eval(context)
    assert result.failure is None, result.failure
    return float(result.plan.tool_poses[-1].translation()[2])


def test_a_changed_setting_in_a_file_reaches_the_built_policy(kitchen_plan, scenario, tmp_path):
    """MakeOrionPolicy built from a YAML file whose final lift is 1 cm, not
    2 mm: the trajectory optimiser inside it sets the box down 8 mm higher."""
    from orion_drake.station import camera_intrinsics
    from orion_drake.systems.orion_policy import MakeOrionPolicy

    plan, _ = kitchen_plan
    shipped = shipped_policy_config_path().read_text()
    changed = shipped.replace("  - !FinalLift\n    height: 0.002", "  - !FinalLift\n    height: 0.01")
    assert changed != shipped
    path = tmp_path / "lift.yaml"
    path.write_text(changed)

    def build(config):
        return MakeOrionPolicy(plan, camera_intrinsics(scenario), np.asarray(scenario.panda.q_home),
                               config=config)

    default = _lifted_release(build(None))
    lifted = _lifted_release(build(load_policy_config(path)))
    assert lifted - default == pytest.approx(0.008, abs=1e-9)


def test_evaluate_refuses_a_bad_policy_config_before_writing(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("placement: {rules: [!NoSuchRule {}]}\n")
    out = tmp_path / "results"
    proc = subprocess.run([sys.executable, "-m", "orion_drake.evaluate", "--policy-config",
                           str(path), "--trials", "1", "--out", str(out), "--no-progress"],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stderr.startswith("error: ") and str(path) in proc.stderr
    assert "Traceback" not in proc.stderr and not out.exists()


def test_evaluate_knows_the_registered_policies():
    from orion_drake.evaluate import EVAL_POLICIES
    from orion_drake.systems.policies import POLICIES

    assert set(EVAL_POLICIES) == set(POLICIES)
