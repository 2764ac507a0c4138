"""The evaluation harness: many seeded trials of a policy, with the
generalisation axes varied, summarised with confidence intervals.

    python -m orion_drake.evaluate --task mug_on_coaster --trials 50 --out RESULTS_DIR
        [--axes layout,camera,background,instance|all|lab|depth_noise,...]
        [--severity 0,0.5,1,2]
        [--policy orion|scripted|hand-motion|dense-correspondence]
        [--perception default|oracle] [--demo-settings kitchen,office,outdoor]
        [--workers N] [--first-seed N] [--ray ADDRESS] [--no-progress]

Trial i of a task has seed first_seed + i; its robot scene (layout, camera,
background, object instance) comes from that seed alone, and its demo video is
the task's synthetic demo in setting ``demo_settings[seed % len]`` (never the
robot's lab scene). Trials are independent: ``--workers N`` runs them in a
local process pool, ``--ray ADDRESS`` on a Ray cluster (optional extra); the
results are the same either way.

RESULTS_DIR gets
  ``config.json``    the configuration (a re-run must match it);
  ``trials.jsonl``   one JSON line per finished trial (task, seed, demo setting,
                     axes values, success, failure mode, timings, safety);
  ``summary.json``   {"policy", "tasks": {task: {"trials", "successes", "rate",
                     "ci95": [lo, hi], "failure_modes": {mode: count}}}, "average_rate",
                     "demo_settings"} (the last: success by demo setting, with a
                     chi-squared test; when the demos came from two settings or more);
  ``summary.md``     the same as a table; ``success.png`` (success stacked with
                     failure modes per task) and ``axes.png`` (success per axis value).
An interrupted run resumes: finished trials are read back, not redone.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import socket
import sys
from collections import Counter
from pathlib import Path

from orion_drake.errors import OrionError, run_cli
from orion_drake.files import check_not_under_a_file, write_atomically

EVAL_POLICIES = ("orion", "pose-trajectory", "scripted", "hand-motion", "dense-correspondence")
FAILURE_MODES = ("missed_tracking", "missed_grasping", "unsatisfied_contacts")


def wilson_interval(successes: int, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score 95 % interval of a success rate."""
    if trials == 0:
        return (0.0, 1.0)
    p = successes / trials
    denom = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == trials else min(1.0, centre + half)
    return (lo, hi)


def _task_names(text: str) -> list[str]:
    from orion_drake.tasks import TASKS

    if text == "all":
        return sorted(TASKS)
    names = [t.strip() for t in text.split(",") if t.strip()]
    unknown = [t for t in names if t not in TASKS]
    if unknown:
        raise OrionError(f"--task: unknown task {unknown[0]!r} (known: {', '.join(sorted(TASKS))}, all)")
    return names


def _prepare_plans(tasks, settings, policy, progress) -> dict:
    """Plan folder per (task, setting), made once in this process."""
    from orion_drake.plan_cache import cached_demo, plan_for_demo

    plans = {}
    if policy == "scripted":
        return plans
    tracker = "dense" if policy == "dense-correspondence" else "lk"
    for task in tasks:
        for setting in settings:
            demo = cached_demo(task, setting, 0, progress=progress)
            plan, path = plan_for_demo(demo, progress=progress, tracker=tracker)
            if policy == "hand-motion":
                from orion_drake.systems.policies import hand_paths_for

                hand_paths_for(plan, path)  # measured once here, read by every trial
            plans[(task, setting)] = str(path)
    return plans


def run_trial(job: dict) -> dict:
    """One trial (a plain function of plain data, for process pools and Ray)."""
    from orion_drake.rollout import run_episode

    from orion_drake.policy.config import policy_config_from_yaml

    policy = job["policy"]
    config = policy_config_from_yaml(job["policy_config"]) if job.get("policy_config") else None
    severity = job.get("severity", 1.0)
    r = run_episode(job["task"], policy, job["seed"],
                    plan=job.get("plan"), perception=job["perception"], axes=tuple(job["axes"]),
                    policy_config=config, progress=False, severity=severity)
    row = {
        "task": job["task"], "seed": job["seed"], "policy": policy,
        "perception": job["perception"], "demo_setting": job.get("demo_setting"),
        "axes": r.details.get("variation", {"axes": list(job["axes"])}),
        "success": r.success, "failure_mode": r.failure_mode, "reason": r.reason,
        "timings_s": {k: round(v, 4) for k, v in r.timings_s.items()},
        "sim_time_s": round(r.sim_time_s, 3),
        "max_table_penetration_m": round(r.max_table_penetration_m, 5),
        "joint_limit_violations": r.joint_limit_violations,
        "max_joint_step_rad": round(r.max_joint_step_rad, 5),
        "trajectory_digest": r.details.get("trajectory_digest"),
    }
    if "severity" in job:
        row["severity"] = severity
    for key in ("disturbance", "recoveries"):
        if key in r.details:
            row[key] = r.details[key]
    return row


def _severity(row: dict) -> float:
    return float(row.get("severity", 1.0))


def _read_finished(path: Path) -> list[dict]:
    """Trials already in trials.jsonl; a torn last line (a crash) is cut off
    the file (``schemas.results.read_trial_rows``)."""
    from orion_drake.schemas.results import read_trial_rows

    if not path.is_file():
        return []
    rows, good = read_trial_rows(path)
    if good < path.stat().st_size:
        with open(path, "r+b") as f:
            f.truncate(good)
    return rows


def _finite_or_none(value):
    """``value`` with NaN and infinite floats (in dicts and lists) as None:
    strict JSON has no such numbers, and a measured figure may be missing."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_or_none(v) for v in value]
    return value


def _append_row(path: Path, row: dict) -> None:
    """Appends one row to trials.jsonl as one write of a whole line, synced
    (checked first as the reader will check it)."""
    from orion_drake.schemas.common import validated
    from orion_drake.schemas.results import TrialRow

    validated(TrialRow, row, f"{path}: new row")
    line = (json.dumps(_finite_or_none(row), allow_nan=False) + "\n").encode()
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
    try:
        os.write(fd, line)
        os.fsync(fd)
    finally:
        os.close(fd)


def summarize(rows: list[dict], policy: str) -> dict:
    """Per task: trials, successes, rate, Wilson CI, failure modes; the
    average; by demo setting; with several severities, the same per severity
    (``by_severity``); with disturbances, how many were applied and recovered."""
    summary = _summarize_rows(rows, policy)
    severities = sorted({_severity(r) for r in rows})
    if len(severities) > 1:
        summary["by_severity"] = {
            f"{s:g}": {k: v for k, v in _summarize_rows(
                [r for r in rows if _severity(r) == s], policy).items()
                if k in ("tasks", "average_rate")}
            for s in severities}
    disturbed = [r for r in rows if (r.get("disturbance") or {}).get("applied")]
    if disturbed:
        summary["disturbances"] = {
            kind: {"applied": len(mine), "successes": sum(r["success"] for r in mine),
                   "recovered": sum(1 for r in mine if r["success"] and r.get("recoveries"))}
            for kind in sorted({r["disturbance"]["kind"] for r in disturbed})
            for mine in [[r for r in disturbed if r["disturbance"]["kind"] == kind]]}
    return summary


def _summarize_rows(rows: list[dict], policy: str) -> dict:
    tasks = {}
    for task in sorted({r["task"] for r in rows}):
        mine = [r for r in rows if r["task"] == task]
        k = sum(r["success"] for r in mine)
        lo, hi = wilson_interval(k, len(mine))
        modes = Counter(r["failure_mode"] for r in mine if not r["success"])
        tasks[task] = {"trials": len(mine), "successes": k, "rate": round(k / len(mine), 4),
                       "ci95": [round(lo, 4), round(hi, 4)],
                       "failure_modes": {m: modes.get(m, 0) for m in FAILURE_MODES}}
    average = sum(t["rate"] for t in tasks.values()) / len(tasks) if tasks else 0.0
    summary = {"policy": policy, "tasks": tasks, "average_rate": round(average, 4)}
    comparison = demo_setting_comparison(rows)
    if comparison is not None:
        summary["demo_settings"] = comparison
    return summary


def demo_setting_comparison(rows: list[dict]) -> dict | None:
    """Success by the setting the demo video came from (the video-diversity
    question), over all tasks: per setting {"trials", "successes", "rate",
    "ci95"}, per task and setting the same counts, and Pearson's chi-squared
    test of independence of success and setting (``"chi2"``, ``"dof"``,
    ``"p_value"``; p = 1 when every trial or none succeeded). None when the
    trials come from fewer than two settings."""
    settings = sorted({r.get("demo_setting") for r in rows if r.get("demo_setting")})
    if len(settings) < 2:
        return None
    per, per_task = {}, {}
    for setting in settings:
        mine = [r for r in rows if r.get("demo_setting") == setting]
        k = sum(r["success"] for r in mine)
        lo, hi = wilson_interval(k, len(mine))
        per[setting] = {"trials": len(mine), "successes": k, "rate": round(k / len(mine), 4),
                        "ci95": [round(lo, 4), round(hi, 4)]}
        for task in sorted({r["task"] for r in mine}):
            n = [r for r in mine if r["task"] == task]
            per_task.setdefault(task, {})[setting] = {"trials": len(n),
                                                      "successes": sum(r["success"] for r in n)}
    table = [[per[s]["successes"], per[s]["trials"] - per[s]["successes"]] for s in settings]
    if all(row[0] == 0 for row in table) or all(row[1] == 0 for row in table):
        chi2, dof, p = 0.0, len(settings) - 1, 1.0
    else:
        from scipy.stats import chi2_contingency

        test = chi2_contingency(table, correction=False)
        chi2, dof, p = float(test[0]), int(test[2]), float(test[1])
    return {"settings": per, "tasks": per_task, "chi2": round(chi2, 4), "dof": dof,
            "p_value": round(p, 4)}


def summary_table(summary: dict) -> str:
    lines = [f"policy: {summary['policy']}", "",
             "| task | trials | success | rate | 95% CI | missed tracking | missed grasping | unsatisfied contacts |",
             "|---|---|---|---|---|---|---|---|"]
    for task, t in summary["tasks"].items():
        fm = t["failure_modes"]
        lines.append(f"| {task} | {t['trials']} | {t['successes']} | {t['rate']:.1%} | "
                     f"{t['ci95'][0]:.1%}-{t['ci95'][1]:.1%} | {fm['missed_tracking']} | "
                     f"{fm['missed_grasping']} | {fm['unsatisfied_contacts']} |")
    lines += ["", f"average success over tasks: {summary['average_rate']:.1%}"]
    by_severity = summary.get("by_severity")
    if by_severity:
        levels = list(by_severity)
        lines += ["", "success by severity of the lab axes:", "",
                  "| task | " + " | ".join(levels) + " |", "|---|" + "---|" * len(levels)]
        for task in summary["tasks"]:
            lines.append(f"| {task} | " + " | ".join(
                (lambda t: f"{t['successes']}/{t['trials']}" if t else "-")(
                    by_severity[s]["tasks"].get(task)) for s in levels) + " |")
        lines.append("| average | " + " | ".join(
            f"{by_severity[s]['average_rate']:.1%}" for s in levels) + " |")
    for kind, d in summary.get("disturbances", {}).items():
        lines += ["", f"{kind} disturbances applied: {d['applied']}, trials then successful: "
                      f"{d['successes']} (after a retry: {d['recovered']})"]
    comparison = summary.get("demo_settings")
    if comparison is not None:
        settings = list(comparison["settings"])
        lines += ["", "success by demo setting:", "",
                  "| task | " + " | ".join(settings) + " |", "|---|" + "---|" * len(settings)]
        for task, cells in comparison["tasks"].items():
            lines.append(f"| {task} | " + " | ".join(
                f"{cells[s]['successes']}/{cells[s]['trials']}" if s in cells else "-"
                for s in settings) + " |")
        lines.append("| all | " + " | ".join(
            f"{c['successes']}/{c['trials']} ({c['rate']:.1%}, {c['ci95'][0]:.1%}-{c['ci95'][1]:.1%})"
            for c in comparison["settings"].values()) + " |")
        lines += ["", f"chi-squared test of independence of success and demo setting: "
                      f"chi2 = {comparison['chi2']:.2f}, dof = {comparison['dof']}, "
                      f"p = {comparison['p_value']:.3f}"]
    return "\n".join(lines) + "\n"


def _figures(rows: list[dict], summary: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np


    tasks = list(summary["tasks"])
    fig, ax = plt.subplots(figsize=(max(4, 1.2 * len(tasks) + 2), 3.6))
    x = np.arange(len(tasks))
    bottom = np.zeros(len(tasks))
    colours = {"success": "#3a7d44", "missed_tracking": "#e0a030", "missed_grasping": "#c0504d",
               "unsatisfied_contacts": "#7f6fb0"}
    for key in ("success",) + FAILURE_MODES:
        vals = np.array([(summary["tasks"][t]["successes"] if key == "success"
                          else summary["tasks"][t]["failure_modes"][key]) / summary["tasks"][t]["trials"]
                         for t in tasks])
        ax.bar(x, vals, bottom=bottom, color=colours[key], label=key.replace("_", " "))
        bottom += vals
    for i, t in enumerate(tasks):
        lo, hi = summary["tasks"][t]["ci95"]
        rate = summary["tasks"][t]["rate"]
        ax.errorbar(i, rate, yerr=[[rate - lo], [hi - rate]], color="black", capsize=4)
    ax.set_xticks(x, [t.replace("_", "\n") for t in tasks], fontsize=8)
    ax.set_ylim(0, 1)
    ax.set_ylabel("fraction of trials")
    ax.set_title(f"{summary['policy']}: success and failure modes (95% Wilson CI)")
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    _save(fig, out / "success.png")

    # Success per axis value.
    groups = {
        "demo setting": lambda r: r.get("demo_setting") or "-",
        "distractors": lambda r: str(len(r["axes"].get("distractors", [])))
        if "table_rgb" in r["axes"] else "none",
        "camera bearing": lambda r: _bearing_bin(r["axes"].get("camera_p_WC")),
        "instance": lambda r: (r["axes"].get("instance") or {}).get("description", "nominal"),
    }
    fig, axes = plt.subplots(1, len(groups), figsize=(3.2 * len(groups), 3.0), sharey=True)
    for ax, (name, key) in zip(axes, groups.items()):
        values = sorted({key(r) for r in rows})
        rates = [np.mean([r["success"] for r in rows if key(r) == v]) for v in values]
        counts = [sum(1 for r in rows if key(r) == v) for v in values]
        ax.bar(range(len(values)), rates, color="#3a7d44")
        ax.set_xticks(range(len(values)), [f"{v}\n(n={c})" for v, c in zip(values, counts)], fontsize=7)
        ax.set_title(name, fontsize=9)
        ax.set_ylim(0, 1)
    axes[0].set_ylabel("success rate")
    fig.tight_layout()
    _save(fig, out / "axes.png")
    if "by_severity" in summary:
        _severity_figure(summary, out, plt)
    plt.close("all")


def _severity_figure(summary: dict, out: Path, plt) -> None:
    """``severity.png``: success rate against the lab axes' severity, per
    task and averaged, with the 50 % line."""
    levels = list(summary["by_severity"])
    x = [float(s) for s in levels]
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    for task in summary["tasks"]:
        rates = [summary["by_severity"][s]["tasks"].get(task, {}).get("rate") for s in levels]
        ax.plot(x, [float("nan") if r is None else r for r in rates], marker=".", lw=0.8,
                alpha=0.6, label=task)
    ax.plot(x, [summary["by_severity"][s]["average_rate"] for s in levels], color="black",
            lw=2.2, marker="o", label="average")
    ax.axhline(0.5, color="grey", ls="--", lw=0.8)
    ax.set_xlabel("severity (1: default)")
    ax.set_ylabel("success rate")
    ax.set_ylim(0, 1.02)
    ax.legend(fontsize=6, loc="lower left")
    fig.tight_layout()
    _save(fig, out / "severity.png")


def _bearing_bin(p) -> str:
    if p is None:
        return "nominal"
    import numpy as np

    bearing = np.degrees(np.arctan2(p[1] - 0.0, p[0] - 0.45))
    return f"{int(np.floor(bearing / 10) * 10)}..{int(np.floor(bearing / 10) * 10 + 10)} deg"


def _save(fig, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, path)


def evaluate(tasks: list[str], trials: int, out: Path, *, policy: str = "orion",
             axes: tuple[str, ...] = ("layout",), perception: str = "default",
             demo_settings: tuple[str, ...] = ("kitchen", "office", "outdoor"),
             workers: int = 1, first_seed: int = 0, ray_address: str | None = None,
             progress: bool = True, figures: bool = True,
             policy_config: str | None = None,
             severities: tuple[float, ...] | None = None) -> dict:
    """Runs (or resumes) an evaluation into ``out``; returns the summary.
    ``policy_config``: the policy's settings as YAML text (``OrionPolicyConfig``;
    None: the shipped defaults), recorded in config.json; ``severities``: the
    lab axes' severities, each seed run at each (None: 1 only)."""
    from tqdm import tqdm

    if policy not in EVAL_POLICIES:
        raise OrionError(f"--policy: unknown policy {policy!r} (known: {', '.join(EVAL_POLICIES)})")
    if not tasks:
        raise OrionError("--task: no task given")
    if trials < 1:
        raise OrionError("--trials must be at least 1")
    if first_seed < 0:
        raise OrionError(f"--first-seed: seeds are >= 0, got {first_seed}")
    if workers < 1:
        raise OrionError("--workers must be at least 1")
    if out.exists() and not out.is_dir():
        raise OrionError(f"--out: {out} is not a directory")
    check_not_under_a_file(out, "--out")
    ray = _connect_ray(ray_address) if ray_address is not None else None
    config = {"tasks": tasks, "policy": policy, "axes": list(axes), "perception": perception,
              "demo_settings": list(demo_settings), "first_seed": first_seed}
    if policy_config is not None:
        from orion_drake.policy.config import policy_config_from_yaml

        policy_config_from_yaml(policy_config)  # Refused here, before any work, when bad.
        config["policy_config"] = policy_config
    if severities is not None:
        config["severities"] = [float(v) for v in severities]
    out.mkdir(parents=True, exist_ok=True)
    config_path = out / "config.json"
    if config_path.is_file():
        from orion_drake.schemas.results import load_results_config

        old = load_results_config(config_path)
        if _comparable(old) != _comparable(config):
            raise OrionError(f"{out}: holds results of another configuration ({config_path}); "
                             "use another --out")
    else:
        write_atomically(config_path, json.dumps(config, indent=1) + "\n")
    trials_path = out / "trials.jsonl"
    finished = _read_finished(trials_path)
    done = {(r["task"], r["seed"], _severity(r)) for r in finished}
    plans = _prepare_plans(tasks, demo_settings, policy, progress)
    levels = [1.0] if severities is None else [float(v) for v in severities]
    jobs = _jobs(tasks, range(first_seed, first_seed + trials), levels, done, plans, {
        "policy": policy, "perception": perception, "axes": list(axes),
        "policy_config": policy_config}, demo_settings, severities is not None)
    bar = tqdm(total=len(jobs), desc="trials", unit="trial", disable=not progress)
    for row in _execute(jobs, workers, ray):
        _append_row(trials_path, row)
        finished.append(row)
        bar.update(1)
    bar.close()
    wanted = {(t, s, v) for t in tasks for s in range(first_seed, first_seed + trials)
              for v in levels}
    rows = sorted((r for r in finished if (r["task"], r["seed"], _severity(r)) in wanted),
                  key=lambda r: (r["task"], r["seed"], _severity(r)))
    summary = summarize(rows, policy)
    write_atomically(out / "summary.json", json.dumps(summary, indent=1) + "\n")
    write_atomically(out / "summary.md", summary_table(summary))
    if figures:
        _figures(rows, summary, out)
    return summary


def _jobs(tasks, seeds, levels, done, plans, common: dict, demo_settings,
          sweep: bool) -> list[dict]:
    """The trials not ``done`` yet: one job per task, seed and severity level
    (``sweep``: the job names its severity)."""
    jobs = []
    for task in tasks:
        for seed in seeds:
            for level in levels:
                if (task, seed, level) in done:
                    continue
                setting = (demo_settings[seed % len(demo_settings)]
                           if common["policy"] != "scripted" else None)
                job = {"task": task, "seed": seed, **common, "demo_setting": setting,
                       "plan": plans.get((task, setting))}
                if sweep:
                    job["severity"] = level
                jobs.append(job)
    return jobs


def _comparable(config: dict) -> dict:
    """A configuration with its task list as a set: a trial's result does not
    depend on the order tasks were run in."""
    return {**config, "tasks": sorted(config.get("tasks", []))}


def _connect_ray(address: str):
    """The ``ray`` module, connected to the cluster at ``address`` (``local``
    starts one on this machine), or one clear error: Ray missing, or nothing
    answering at a ``HOST:PORT`` address (Ray itself would retry for minutes)."""
    try:
        import ray
    except ImportError:
        raise OrionError("--ray needs Ray: pip install 'orion_drake[ray]'") from None
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if sep and port.isdigit():
        try:
            socket.create_connection((host, int(port)), timeout=5).close()
        except OSError as e:
            raise OrionError(f"--ray: no Ray cluster answers at {address} "
                             f"({e.strerror or e})") from None
    try:
        ray.init(address=address, ignore_reinit_error=True, log_to_driver=False)
    except (ConnectionError, ValueError) as e:
        raise OrionError(f"--ray: cannot connect to a Ray cluster at {address}: {e}") from None
    return ray


def _execute(jobs: list[dict], workers: int, ray):
    """Trial results in job order; on Ray when ``ray`` is the connected module."""
    if ray is not None:
        remote = ray.remote(run_trial)
        refs = [remote.remote(job) for job in jobs]
        for ref in refs:
            yield ray.get(ref)
        return
    if workers == 1 or len(jobs) <= 1:
        for job in jobs:
            yield run_trial(job)
        return
    import multiprocessing as mp

    with mp.get_context("spawn").Pool(workers, maxtasksperchild=8) as pool:
        yield from pool.imap(run_trial, jobs)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m orion_drake.evaluate",
                                description="Evaluate a policy over seeded trials and generalisation axes.")
    p.add_argument("--task", default="mug_on_coaster", help="a task, a comma list, or 'all'")
    p.add_argument("--trials", type=int, default=50, help="trials per task (default: %(default)s)")
    p.add_argument("--axes", default="layout",
                   help="axes varied per trial: any of layout,camera,background,instance "
                        "(the paper's four: 'all') and depth_noise,calibration,physics,"
                        "disturbance ('lab': all eight) (default: %(default)s)")
    p.add_argument("--severity", metavar="S[,S...]",
                   help="severities of the lab axes, each seed run at each, e.g. 0,0.5,1,2 "
                        "(default: 1)")
    p.add_argument("--policy", default="orion", choices=EVAL_POLICIES)
    p.add_argument("--perception", default="default", choices=("default", "oracle"))
    p.add_argument("--demo-settings", default="kitchen,office,outdoor",
                   help="demo video settings, used in turn by seed (default: %(default)s)")
    p.add_argument("--workers", type=int, default=1, help="local worker processes")
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--ray", metavar="ADDRESS",
                   help="run the trials on the Ray cluster at ADDRESS (HOST:PORT, ray://HOST:PORT, "
                        "auto; local starts one here)")
    p.add_argument("--policy-config", type=Path, metavar="FILE",
                   help="the ORION policy's settings (YAML; see diagrams/orion_policy.yaml)")
    p.add_argument("--out", type=Path, required=True, metavar="RESULTS_DIR")
    p.add_argument("--no-figures", action="store_true")
    p.add_argument("--no-progress", action="store_true")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)

    def body():
        from orion_drake.synth.settings import SETTINGS
        from orion_drake.variation import parse_axes, parse_severities

        tasks = _task_names(args.task)
        axes = parse_axes(args.axes)
        severities = None if args.severity is None else parse_severities(args.severity)
        settings = tuple(s.strip() for s in args.demo_settings.split(",") if s.strip())
        bad = [s for s in settings if s not in SETTINGS]
        if bad or not settings:
            raise OrionError(f"--demo-settings: unknown setting {bad[0]!r} (known: "
                             f"{', '.join(SETTINGS)})" if bad else "--demo-settings: none given")
        policy_config = None
        if args.policy_config is not None:
            from orion_drake.policy.config import load_policy_config, policy_config_to_yaml

            policy_config = policy_config_to_yaml(load_policy_config(args.policy_config))
        summary = evaluate(tasks, args.trials, args.out, policy=args.policy, axes=axes,
                           perception=args.perception, demo_settings=settings,
                           workers=args.workers, first_seed=args.first_seed,
                           ray_address=args.ray, progress=not args.no_progress,
                           figures=not args.no_figures, policy_config=policy_config,
                           severities=severities)
        print(summary_table(summary), end="")
        print(f"results: {args.out}")

    return run_cli(body, "evaluate", resumable=True)


if __name__ == "__main__":
    sys.exit(main())
