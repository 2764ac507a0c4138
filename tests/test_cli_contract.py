"""The command-line contract (``errors.run_cli``) and the output rules
(``files``): one ``error:`` line and exit 2 for bad input, 130 for Ctrl-C,
1 and a log file for a bug; outputs never overlap inputs; folders replaced
only when this project wrote them; results rows tolerate only a torn last line."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from orion_drake import evaluate as evaluate_module
from orion_drake.errors import OrionError, ScenarioError, run_cli
from orion_drake.files import check_apart, check_replaceable, replace_folder
from orion_drake.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def _cli(module: str, *args: str, cwd: Path, env: dict | None = None):
    proc = subprocess.run([sys.executable, "-m", module, *args], cwd=cwd, capture_output=True,
                          text=True, timeout=300, env={**os.environ, **(env or {})})
    return proc.returncode, proc.stderr.strip().splitlines()


def _assert_one_error_line(code, lines, needle, status=2):
    assert code == status, lines
    assert len(lines) == 1 and lines[0].startswith("error:"), lines
    assert needle in lines[0], lines
    assert "Traceback" not in lines[0]


def test_bad_input_is_one_line_and_exit_2(capsys):
    def body():
        raise OrionError("camera.json: fx: must be a finite number")
    assert run_cli(body) == 2
    assert capsys.readouterr().err == "error: camera.json: fx: must be a finite number\n"


def test_ctrl_c_is_one_line_and_exit_130(capsys):
    def body():
        raise KeyboardInterrupt
    assert run_cli(body, "evaluate", resumable=True) == 130
    assert capsys.readouterr().err == "error: interrupted; rerun the same command to resume\n"


def test_a_bug_is_one_line_naming_its_log_and_exit_1(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("ORION_DRAKE_LOGS", str(tmp_path / "logs"))

    def body():
        return {}["missing"]
    assert run_cli(body, "plan") == 1
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith("error: internal error (KeyError") and "Traceback" not in line
    (log,) = (tmp_path / "logs").glob("plan-*.log")
    assert str(log) in line and "Traceback" in log.read_text()


def test_evaluate_ctrl_c_says_how_to_resume(monkeypatch, capsys, tmp_path):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt
    monkeypatch.setattr(evaluate_module, "evaluate", interrupted)
    assert evaluate_module.main(["--task", "mug_on_coaster", "--out", str(tmp_path / "r")]) == 130
    assert "rerun the same command to resume" in capsys.readouterr().err


@pytest.mark.parametrize("args, needle", [
    (["--first-seed", "-1"], "--first-seed"),
    (["--task", ""], "--task: no task given"),
])
def test_evaluate_refuses_bad_numbers_and_empty_tasks(tmp_path, args, needle):
    out = tmp_path / "results"
    code, lines = _cli("orion_drake.evaluate", "--trials", "1", *args, "--out", str(out),
                       cwd=tmp_path)
    _assert_one_error_line(code, lines, needle)
    assert not out.exists()


def test_evaluate_out_under_a_file_is_one_error(tmp_path):
    (tmp_path / "somefile").write_text("x")
    code, lines = _cli("orion_drake.evaluate", "--out", str(tmp_path / "somefile" / "x"),
                       cwd=tmp_path)
    _assert_one_error_line(code, lines, "is a file, not a folder")


def _row(seed, **extra):
    return {"task": "mug_on_coaster", "seed": seed, "policy": "orion", "success": True,
            "failure_mode": None, "reason": "ok", "trajectory_digest": "ab", **extra}


def test_a_torn_last_row_is_cut_and_the_rest_kept(tmp_path):
    path = tmp_path / "trials.jsonl"
    whole = "".join(json.dumps(_row(s)) + "\n" for s in range(3))
    path.write_text(whole + json.dumps(_row(3))[:17])
    rows = evaluate_module._read_finished(path)
    assert [r["seed"] for r in rows] == [0, 1, 2]
    assert path.read_text() == whole


@pytest.mark.parametrize("bad, needle", [
    ("{not json", "line 2: not a JSON row"),
    (json.dumps({**_row(1), "seed": -4}), "line 2: seed"),
    (json.dumps({k: v for k, v in _row(1).items() if k != "success"}), "line 2: success"),
    ('{"seed": NaN}', "line 2: not a JSON row"),
])
def test_a_bad_row_inside_the_file_is_an_error_naming_the_line(tmp_path, bad, needle):
    path = tmp_path / "trials.jsonl"
    text = json.dumps(_row(0)) + "\n" + bad + "\n" + json.dumps(_row(2)) + "\n"
    path.write_text(text)
    with pytest.raises(OrionError, match=needle):
        evaluate_module._read_finished(path)
    assert path.read_text() == text, "a damaged results file is left as it is"


@pytest.mark.parametrize("config, needle", [
    ({"tasks": "mug_on_coaster"}, "tasks"),
    ([1, 2], "(top level)"),
    ({"tasks": ["mug_on_coaster"], "policy": "orion", "axes": ["layout"],
      "perception": "default", "demo_settings": ["kitchen"], "first_seed": -1}, "first_seed"),
])
def test_a_results_config_of_the_wrong_shape_is_one_error(tmp_path, config, needle):
    out = tmp_path / "results"
    out.mkdir()
    (out / "config.json").write_text(json.dumps(config))
    code, lines = _cli("orion_drake.evaluate", "--trials", "1", "--out", str(out), cwd=tmp_path)
    _assert_one_error_line(code, lines, needle)


def test_run_refuses_bad_seeds_and_output_paths_before_the_rollout(tmp_path):
    (tmp_path / "somefile").write_text("x")
    plan = tmp_path / "plan"
    plan.mkdir()
    for args, needle in ((["--seed", "-1"], "--seed"),
                         (["--json", str(tmp_path / "somefile" / "r.json")], "is a file"),
                         (["--json", str(plan / "r.json"), "--plan", str(plan)], "plan folder")):
        code, lines = _cli("orion_drake.run", "--no-record", *args, cwd=tmp_path)
        _assert_one_error_line(code, lines, needle)
    assert list(plan.iterdir()) == []


def test_outputs_never_overlap_inputs(tmp_path):
    demo = tmp_path / "demo"
    for out in (demo, demo / "plan", tmp_path):
        with pytest.raises(OrionError, match="demo"):
            check_apart(out, {"demo": demo})
    check_apart(tmp_path / "plan", {"demo": demo, "boxes": None})


def test_overwrite_replaces_only_the_projects_own_folders(tmp_path):
    theirs = tmp_path / "photos"
    theirs.mkdir()
    (theirs / "holiday.jpg").write_text("x")
    with pytest.raises(OrionError, match="already exists"):
        check_replaceable(theirs, lambda p: False, "plan folder", overwrite=False)
    with pytest.raises(OrionError, match="not a plan folder written by orion_drake"):
        check_replaceable(theirs, lambda p: False, "plan folder", overwrite=True)
    check_replaceable(theirs, lambda p: True, "plan folder", overwrite=True)


def test_a_replaced_folder_leaves_no_backup_and_clears_stale_ones(tmp_path):
    dest = tmp_path / "plan"
    dest.mkdir()
    (dest / "old.txt").write_text("old")
    stale = tmp_path / ".plan.old-999999999"  # Of a process that no longer runs.
    stale.mkdir()
    staged = tmp_path / ".plan.new"
    staged.mkdir()
    (staged / "new.txt").write_text("new")
    replace_folder(staged, dest)
    assert [p.name for p in tmp_path.iterdir()] == ["plan"]
    assert [p.name for p in dest.iterdir()] == ["new.txt"]


def test_hand_paths_go_to_the_cache_not_the_plan_folder(tmp_path, monkeypatch):
    from orion_drake.policy import hand_motion
    from orion_drake.systems.policies import hand_paths_for

    monkeypatch.setenv("ORION_DRAKE_CACHE", str(tmp_path / "cache"))
    plan_dir = tmp_path / "plan"
    plan_dir.mkdir()
    (plan_dir / "plan.json").write_text("{}")
    monkeypatch.setattr(hand_motion, "demo_hand_paths", lambda plan: {0: np.ones((4, 3))})
    assert np.array_equal(hand_paths_for(None, plan_dir)[0], np.ones((4, 3)))
    assert [p.name for p in plan_dir.iterdir()] == ["plan.json"]

    def measured_again(plan):
        raise AssertionError("the cached paths should be read")
    monkeypatch.setattr(hand_motion, "demo_hand_paths", measured_again)
    assert np.array_equal(hand_paths_for(None, plan_dir)[0], np.ones((4, 3)))


@pytest.mark.parametrize("uri, needle", [
    ("package://orion_drake_models/../../etc/passwd", "leaves the package"),
    ("file:///etc/passwd", "package:// URI"),
    ("/etc/passwd", "package:// URI"),
])
def test_model_paths_stay_in_the_registered_package(tmp_path, uri, needle):
    path = tmp_path / "s.yaml"
    path.write_text(f"base: station_base.yaml\ndirectives:\n- add_model: {{name: m, file: '{uri}'}}\n")
    with pytest.raises(ScenarioError, match=needle):
        load_scenario(path)


def test_a_scenario_that_is_not_utf8_is_one_error(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_bytes(b"base: station_base.yaml\nobjects: [\xff\xfe]\n")
    with pytest.raises(ScenarioError, match="not UTF-8"):
        load_scenario(path)


def test_a_new_row_is_strict_json_and_checked_before_it_is_written(tmp_path):
    path = tmp_path / "trials.jsonl"
    evaluate_module._append_row(path, _row(0, timings_s={"ik": float("nan")}))
    assert json.loads(path.read_text())["timings_s"] == {"ik": None}
    with pytest.raises(OrionError, match="new row: seed"):
        evaluate_module._append_row(path, _row(-1))
    assert len(path.read_text().splitlines()) == 1
