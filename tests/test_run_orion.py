"""``python -m orion_drake.run`` with the ORION policy, end to end."""

import json
import os
import shutil
import subprocess
import sys

import pytest

STAGES = {"perception", "matching", "registration", "warping", "optimization", "ik", "simulation"}


def _run(args, cwd, env=None):
    return subprocess.run([sys.executable, "-m", "orion_drake.run", *args, "--no-progress"],
                          capture_output=True, text=True, cwd=cwd,
                          env=dict(os.environ, **(env or {})))


def test_no_flags_learns_from_the_cached_demo_and_records(demos, tmp_path):
    """With no other flag than the task: the cached kitchen demo is planned,
    the closed loop runs, the result is printed and a recording written."""
    cache = tmp_path / "cache"
    # The cache as a first run leaves it (the same spec the fixture synthesized).
    shutil.copytree(demos["kitchen"], cache / "demos" / "mug_on_coaster_kitchen_seed0")
    work = tmp_path / "work"
    work.mkdir()
    proc = _run(["--task", "mug_on_coaster"], work, {"ORION_DRAKE_CACHE": str(cache)})
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "policy=orion seed=0: SUCCESS" in proc.stdout
    assert "timings:" in proc.stdout and "safety:" in proc.stdout
    html = work / "orion_drake_mug_on_coaster_orion_seed0.html"
    assert html.is_file() and html.stat().st_size > 100_000
    plans = list((cache / "plans").iterdir())
    assert len(plans) == 1 and (plans[0] / "plan.json").is_file()


def test_json_result_is_safe_and_deterministic(kitchen_plan, tmp_path):
    _, plan_dir = kitchen_plan
    results = []
    for k in range(2):
        out = tmp_path / f"r{k}.json"
        proc = _run(["--plan", str(plan_dir), "--seed", "2", "--json", str(out), "--no-record"],
                    tmp_path)
        assert proc.returncode == 0, proc.stderr[-2000:]
        results.append(json.loads(out.read_text()))
    r = results[0]
    assert r["policy"] == "orion" and r["success"] is True and r["failure_mode"] is None
    assert STAGES <= set(r["timings_s"])
    assert r["max_table_penetration_m"] <= 0.005
    assert r["max_joint_step_rad"] <= 0.5
    assert r["joint_limit_violations"] == 0
    # Same seed: the same outcome, decisions and recorded arm trajectory.
    assert results[1]["details"] == r["details"]
    assert [d["grasp_p_W"] for d in results[1]["decisions"] if "grasp_p_W" in d] == \
        [d["grasp_p_W"] for d in r["decisions"] if "grasp_p_W" in d]
    assert not list(tmp_path.glob("*.html"))


@pytest.mark.parametrize("flag", ["--demo", "--plan"])
def test_bad_demo_or_plan_folder_exits_2(tmp_path, flag):
    missing = tmp_path / "nowhere"
    proc = _run([flag, str(missing), "--no-record"], tmp_path,
                {"ORION_DRAKE_CACHE": str(tmp_path / "cache")})
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert str(missing) in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_scripted_policy_refuses_orion_flags(tmp_path):
    proc = _run(["--policy", "scripted", "--perception", "oracle"], tmp_path)
    assert proc.returncode == 2 and "not for --policy scripted" in proc.stderr
