"""The scripted policy grasps, carries and places the mug in physics (friction
grasps: nothing is welded)."""

import json
import subprocess
import sys

import pytest

from orion_drake.rollout import run_episode

FAST_SEEDS = [0, 1, 2]


@pytest.fixture(scope="module")
def results():
    return {seed: run_episode(policy="scripted", seed=seed, progress=False) for seed in FAST_SEEDS}


@pytest.mark.parametrize("seed", FAST_SEEDS)
def test_scripted_policy_places_mug_on_coaster(results, seed):
    r = results[seed]
    assert r.success, r.reason
    assert r.failure_mode is None
    assert r.details["max_lift_m"] > 0.08  # really lifted by friction
    assert r.details["tilt_deg"] < 5.0
    assert r.max_joint_step_rad <= 0.5


def test_same_seed_same_rollout(results):
    again = run_episode(policy="scripted", seed=FAST_SEEDS[0], progress=False)
    first = results[FAST_SEEDS[0]]
    assert again.details == first.details
    assert again.sim_time_s == first.sim_time_s


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(3, 20))
def test_scripted_policy_many_seeds(seed):
    r = run_episode(policy="scripted", seed=seed, progress=False)
    assert r.success, r.reason


def test_cli_json_and_recording(tmp_path):
    out = tmp_path / "result.json"
    html = tmp_path / "rollout.html"
    proc = subprocess.run(
        [sys.executable, "-m", "orion_drake.run", "--task", "mug_on_coaster", "--policy",
         "scripted", "--seed", "3", "--json", str(out), "--record", str(html), "--no-progress"],
        capture_output=True, text=True, cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    assert "SUCCESS" in proc.stdout
    result = json.loads(out.read_text())
    assert {"task", "policy", "seed", "success", "failure_mode", "sim_time_s",
            "wall_time_s"} <= set(result)
    assert result["task"] == "mug_on_coaster" and result["policy"] == "scripted"
    assert result["seed"] == 3 and result["success"] is True and result["failure_mode"] is None
    text = html.read_text()
    assert "<html" in text.lower() and "meshcat" in text.lower()
    assert len(text) > 100_000  # the scene and the animation are embedded
    assert list(tmp_path.glob(".*.tmp")) == []


def test_a_diverged_simulation_is_a_failed_trial(monkeypatch):
    """Contact forces that blow up (NaN poses) end the rollout as a failure
    with its reason, rather than ending an evaluation of many trials."""
    from pydrake.systems.analysis import Simulator

    from orion_drake import rollout

    class Diverging(Simulator):
        def AdvanceTo(self, t):
            if t > 1.0:
                raise RuntimeError("SceneGraph encountered a non-finite value (e.g., NaN or "
                                   "infinity) on a pose input port.")
            return super().AdvanceTo(t)

    monkeypatch.setattr(rollout, "Simulator", Diverging)
    r = run_episode("mug_on_coaster", "scripted", 0, progress=False)
    assert not r.success and r.failure_mode is not None
    assert r.reason.startswith("the simulation diverged at t = ")
    assert r.details["simulation_diverged"] is True
    assert r.sim_time_s < 1.5
