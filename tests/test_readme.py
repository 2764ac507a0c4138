"""The README's examples run as written."""

import re
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator

README = Path(__file__).resolve().parents[1] / "README.md"


def _python_block_after(heading: str) -> str:
    text = README.read_text()
    section = text[text.index(heading):]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_the_policy_diagram_example_builds_and_runs(kitchen_plan):
    _, plan_dir = kitchen_plan
    code = _python_block_after("## The ORION policy in your own diagram")
    assert "PLAN_DIR" in code
    namespace = {}
    exec(compile(code.replace("PLAN_DIR", str(plan_dir)), "README.md", "exec"), namespace)
    diagram = namespace["builder"].Build()
    simulator = Simulator(diagram)
    simulator.Initialize()
    simulator.AdvanceTo(0.5)   # the reset towards home: the policy drives the arm
    policy = namespace["policy"]
    mode = policy.GetOutputPort("mode").Eval(policy.GetMyContextFromRoot(simulator.get_context()))
    assert mode.mode == "reset"
    q_d = policy.GetOutputPort("panda.desired_state").Eval(
        policy.GetMyContextFromRoot(simulator.get_context()))
    assert np.all(np.isfinite(q_d))


def test_the_station_example_builds():
    code = _python_block_after("## Use the station in your own diagram")
    namespace = {}
    exec(compile(code, "README.md", "exec"), namespace)
    assert namespace["station"].HasOutputPort("camera0.rgb_image")
