"""The evaluation harness: trials, summary, resume, figures."""

import importlib.util
import json
from pathlib import Path
import shutil
import subprocess
import sys

import pytest

from orion_drake.evaluate import summarize, wilson_interval
from orion_drake.tasks import TASKS

HAVE_RAY = importlib.util.find_spec("ray") is not None


def test_wilson_interval_known_values():
    lo, hi = wilson_interval(5, 10)
    assert abs(lo - 0.2366) < 1e-3 and abs(hi - 0.7634) < 1e-3
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and abs(hi - 0.2775) < 1e-3
    lo, hi = wilson_interval(50, 50)
    assert hi == 1.0 and abs(lo - 0.9287) < 1e-3


def test_summary_counts_failure_modes():
    rows = [{"task": "t", "success": True, "failure_mode": None},
            {"task": "t", "success": False, "failure_mode": "missed_grasping"},
            {"task": "u", "success": False, "failure_mode": "missed_tracking"}]
    s = summarize(rows, "orion")
    assert s["tasks"]["t"]["successes"] == 1 and s["tasks"]["t"]["rate"] == 0.5
    assert s["tasks"]["t"]["failure_modes"]["missed_grasping"] == 1
    assert s["tasks"]["u"]["failure_modes"]["missed_tracking"] == 1
    assert s["average_rate"] == 0.25


def _evaluate(out, cache, *extra, tasks="all"):
    return subprocess.run(
        [sys.executable, "-m", "orion_drake.evaluate", "--task", tasks, "--trials", "1",
         "--axes", "all", "--demo-settings", "kitchen", "--workers", "2", "--out", str(out),
         "--no-progress", *extra],
        capture_output=True, text=True, env={**__import__("os").environ,
                                             "ORION_DRAKE_CACHE": str(cache)})


@pytest.mark.slow
def test_one_trial_of_every_task_then_resume(demos, tmp_path):
    _one_trial_then_resume(demos, tmp_path, sorted(TASKS))


def test_one_trial_then_resume(tmp_path):
    """The default suite's share: the harness on one task with the scripted
    policy (ORION's plans through evaluate: the slow test above)."""
    _one_trial_then_resume(None, tmp_path, ["mug_on_coaster"], policy="scripted")


def _one_trial_then_resume(demos, tmp_path, tasks, policy="orion"):
    cache = tmp_path / "cache"
    if demos is not None:
        shutil.copytree(demos["kitchen"], cache / "demos" / "mug_on_coaster_kitchen_seed0")
    out = tmp_path / "results"
    names = ",".join(tasks)
    other_policy = "orion" if policy == "scripted" else "scripted"
    proc = _evaluate(out, cache, "--policy", policy, tasks=names)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = (out / "trials.jsonl").read_text().splitlines()
    assert len(lines) == len(tasks)
    rows = [json.loads(line) for line in lines]
    assert sorted(r["task"] for r in rows) == tasks
    row = next(r for r in rows if r["task"] == "mug_on_coaster")
    assert {"task", "seed", "axes", "success", "failure_mode", "timings_s",
            "demo_setting"} <= set(row)
    assert row["demo_setting"] == ("kitchen" if policy != "scripted" else None)
    assert {"camera_p_WC", "table_rgb", "distractors", "instance"} <= set(row["axes"])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["policy"] == policy and set(summary["tasks"]) == set(tasks)
    t = summary["tasks"]["mug_on_coaster"]
    assert t["trials"] == 1 and t["successes"] == int(row["success"])
    lo, hi = t["ci95"]
    assert 0.0 <= lo <= t["rate"] <= hi <= 1.0
    for name in ("success.png", "axes.png"):
        assert (out / name).stat().st_size > 5000
    assert "| mug_on_coaster | 1 |" in (out / "summary.md").read_text()
    assert "mug_on_coaster" in proc.stdout

    # A torn last line (a crash mid-write) is dropped; finished trials are not redone.
    with open(out / "trials.jsonl", "a") as f:
        f.write('{"task": "mug_on')
    again = _evaluate(out, cache, "--policy", policy, tasks=names)
    assert again.returncode == 0, again.stderr[-2000:]
    assert (out / "trials.jsonl").read_text().splitlines() == lines
    assert json.loads((out / "summary.json").read_text()) == summary

    # Another configuration into the same folder is refused, named.
    other = _evaluate(out, cache, "--policy", other_policy, tasks=names)
    assert other.returncode == 2 and "another configuration" in other.stderr


@pytest.mark.parametrize("args, needle", [
    (["--task", "juggle"], "juggle"),
    (["--axes", "layout,colour"], "colour"),
    (["--trials", "0"], "--trials"),
    (["--demo-settings", "moon"], "moon"),
])
def test_bad_arguments_exit_2(tmp_path, args, needle):
    proc = subprocess.run([sys.executable, "-m", "orion_drake.evaluate", "--out",
                           str(tmp_path / "r"), "--no-progress", *args],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and needle in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.skipif(HAVE_RAY, reason="Ray is installed here")
def test_ray_missing_is_one_clear_error_before_any_work(tmp_path):
    out = tmp_path / "r"
    proc = subprocess.run([sys.executable, "-m", "orion_drake.evaluate", "--ray", "local",
                           "--out", str(out), "--no-progress"], capture_output=True, text=True)
    assert proc.returncode == 2 and "orion_drake[ray]" in proc.stderr
    assert "Traceback" not in proc.stderr and not out.exists()


@pytest.mark.skipif(not HAVE_RAY, reason="needs the ray extra: pip install -e '.[ray]'")
def test_an_unreachable_ray_cluster_is_one_clear_error_before_any_work(tmp_path):
    out = tmp_path / "r"
    proc = subprocess.run([sys.executable, "-m", "orion_drake.evaluate", "--ray", "127.0.0.1:1",
                           "--out", str(out), "--no-progress"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2 and "no Ray cluster answers at 127.0.0.1:1" in proc.stderr
    assert "Traceback" not in proc.stderr and not out.exists()


def _two_mug_trials(demos, tmp_path, *runs):
    """The trial rows (timings left out) of 2 mug_on_coaster trials on all
    axes, from the kitchen demo, run once per argument list in ``runs``."""
    cache = tmp_path / "cache"
    shutil.copytree(demos["kitchen"], cache / "demos" / "mug_on_coaster_kitchen_seed0")
    rows = []
    for i, args in enumerate(runs):
        out = tmp_path / f"run{i}"
        proc = subprocess.run(
            [sys.executable, "-m", "orion_drake.evaluate", "--trials", "2", "--axes", "all",
             "--demo-settings", "kitchen", *args, "--out", str(out),
             "--no-progress", "--no-figures"],
            capture_output=True, text=True, env={**__import__("os").environ,
                                                 "ORION_DRAKE_CACHE": str(cache)})
        assert proc.returncode == 0, proc.stderr[-2000:]
        rows.append([{k: v for k, v in json.loads(line).items() if k != "timings_s"}
                     for line in (out / "trials.jsonl").read_text().splitlines()])
    return rows


@pytest.mark.slow
def test_workers_give_the_same_results(demos, tmp_path):
    one, two = _two_mug_trials(demos, tmp_path, ["--workers", "1"], ["--workers", "2"])
    assert one == two


@pytest.mark.skipif(not HAVE_RAY, reason="needs the ray extra: pip install -e '.[ray]'")
def test_ray_gives_the_same_results_as_the_local_run(demos, tmp_path):
    """``--ray ADDRESS`` (here ``local``: a Ray cluster of this machine) runs
    the same trials as the local loop, with identical results."""
    local, ray = _two_mug_trials(demos, tmp_path, ["--workers", "1"], ["--ray", "local"])
    assert len(local) == 2
    assert local == ray


def test_success_by_demo_setting_is_tested_for_independence():
    """The video-diversity question: does success depend on the setting the
    demo came from? Pearson's chi-squared on the settings' success counts."""
    from orion_drake.evaluate import summary_table

    def rows(counts):
        out = []
        for setting, (k, n) in counts.items():
            out += [{"task": "t", "demo_setting": setting, "success": i < k,
                     "failure_mode": None if i < k else "missed_grasping"} for i in range(n)]
        return out

    s = summarize(rows({"kitchen": (35, 40), "office": (26, 30), "outdoor": (26, 30)}), "orion")
    c = s["demo_settings"]
    assert c["settings"]["office"] == {"trials": 30, "successes": 26, "rate": 0.8667,
                                       "ci95": [0.7032, 0.9469]}
    assert c["tasks"]["t"]["kitchen"] == {"trials": 40, "successes": 35}
    assert c["dof"] == 2 and abs(c["chi2"] - 0.0147) < 1e-3 and c["p_value"] > 0.9
    different = summarize(rows({"kitchen": (38, 40), "office": (15, 30), "outdoor": (26, 30)}),
                          "orion")["demo_settings"]
    assert different["p_value"] < 0.001
    assert "p = 0.000" in summary_table(summarize(rows({"kitchen": (38, 40), "office": (15, 30),
                                                        "outdoor": (26, 30)}), "orion"))
    # All succeeded: no evidence of a difference; one setting: no comparison.
    assert summarize(rows({"kitchen": (5, 5), "office": (4, 4)}), "o")["demo_settings"]["p_value"] == 1.0
    assert "demo_settings" not in summarize(rows({"kitchen": (3, 5)}), "o")


def test_a_run_resumes_with_its_tasks_named_in_another_order(tmp_path):
    # Trials are independent: a results folder made with the tasks in one order
    # is resumed with them in another, its finished trials read back, not redone;
    # another policy into it is still refused.
    from orion_drake.errors import OrionError
    from orion_drake.evaluate import evaluate

    out = tmp_path / "r"
    out.mkdir()
    config = {"tasks": ["pour_juice", "mug_on_coaster"], "policy": "scripted",
              "axes": ["layout"], "perception": "default",
              "demo_settings": ["kitchen", "office", "outdoor"], "first_seed": 0}
    (out / "config.json").write_text(json.dumps(config))
    rows = [{"task": t, "seed": s, "policy": "scripted", "demo_setting": None,
             "success": s == 0, "failure_mode": None if s == 0 else "missed_grasping"}
            for t in config["tasks"] for s in range(2)]
    (out / "trials.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    summary = evaluate(["mug_on_coaster", "pour_juice"], 2, out, policy="scripted",
                       progress=False, figures=False)
    assert {t: (v["trials"], v["successes"]) for t, v in summary["tasks"].items()} == {
        "mug_on_coaster": (2, 1), "pour_juice": (2, 1)}
    assert len((out / "trials.jsonl").read_text().splitlines()) == 4
    with pytest.raises(OrionError, match="another configuration"):
        evaluate(["mug_on_coaster", "pour_juice"], 2, out, policy="hand-motion",
                 progress=False, figures=False)


@pytest.mark.slow
def test_a_resumed_acceptance_run_checks_its_finished_trials_first(tmp_path):
    # A results folder carried across commits is resumed only while the code
    # still behaves the same: its finished trials, run again, must match.
    from benchmarks.acceptance import check_finished, main
    from orion_drake.evaluate import evaluate

    out = tmp_path / "acc"
    evaluate(["mug_on_coaster"], 1, out / "orion-all-axes", policy="scripted",
             progress=False, figures=False)
    assert check_finished(out / "orion-all-axes", 1) == []
    trials = out / "orion-all-axes" / "trials.jsonl"
    row = json.loads(trials.read_text())
    assert row["trajectory_digest"]
    trials.write_text(json.dumps(dict(row, trajectory_digest="0" * 16)) + "\n")
    with pytest.raises(SystemExit) as stop:
        main(["--out", str(out), "--tasks", "mug_on_coaster", "--trials", "1",
              "--check-finished", "1", "--no-scaling"])
    assert stop.value.code == 2


@pytest.mark.parametrize("args, message", [
    (["--tasks", "no_such_task"], "unknown task 'no_such_task'"),
    (["--baseline-trials", "0"], "--baseline-trials must be at least 1"),
    (["--check-finished", "-1"], "--check-finished must not be negative"),
])
def test_the_acceptance_benchmark_refuses_bad_arguments(tmp_path, args, message):
    out = tmp_path / "acc"
    run = subprocess.run([sys.executable, "-m", "benchmarks.acceptance", "--out", str(out), *args],
                         capture_output=True, text=True, cwd=Path(__file__).resolve().parents[1])
    assert run.returncode == 2
    assert message in run.stderr and "Traceback" not in run.stderr
    assert not out.exists()
