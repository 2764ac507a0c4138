import subprocess
import sys

import numpy as np
import pytest

from orion_drake.scenario import load_scenario
from orion_drake.station import MakeStation


@pytest.fixture(scope="session")
def scenario():
    return load_scenario("mug_on_coaster")


@pytest.fixture(scope="session")
def station(scenario):
    return MakeStation(scenario)


@pytest.fixture
def rng():
    return np.random.default_rng(0)


@pytest.fixture(scope="session")
def demos(tmp_path_factory):
    """mug_on_coaster demos (seed 0) in the three settings, synthesized once:
    kitchen through the command line, the others through the library."""
    from orion_drake.synth.demonstrator import DemoSpec, synthesize

    root = tmp_path_factory.mktemp("demos")
    out = {}
    proc = subprocess.run([sys.executable, "-m", "orion_drake.demo", "synth", "--task",
                           "mug_on_coaster", "--setting", "kitchen", "--seed", "0", "--out",
                           str(root / "kitchen"), "--no-progress"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    out["kitchen"] = root / "kitchen"
    for setting in ("office", "outdoor"):
        synthesize(DemoSpec(setting=setting, seed=0), root / setting, progress=False)
        out[setting] = root / setting
    return out


@pytest.fixture(scope="session")
def kitchen_plan(demos, tmp_path_factory):
    """The plan of the kitchen demo, saved to a folder: (plan, folder)."""
    from orion_drake.oog import save_plan
    from orion_drake.planning.build_plan import build_plan

    plan, _ = build_plan(demos["kitchen"])
    path = tmp_path_factory.mktemp("plans") / "kitchen"
    save_plan(plan, path)
    return plan, path


@pytest.fixture(scope="session")
def robot_view(scenario, station):
    """What the robot camera sees at home in layout seed 0: a dict of rgb,
    depth, label, X_WC, K, the layout, and the station."""
    from orion_drake.station import camera_intrinsics, station_plant
    from orion_drake.tasks import get_task
    from orion_drake.tasks.base import set_layout

    plant = station_plant(station)
    context = station.CreateDefaultContext()
    layout = get_task("mug_on_coaster").sample_layout(0)
    set_layout(plant, plant.GetMyMutableContextFromRoot(context), layout)
    return {
        "rgb": station.GetOutputPort("camera0.rgb_image").Eval(context),
        "depth": station.GetOutputPort("camera0.depth_image").Eval(context),
        "label": station.GetOutputPort("camera0.label_image").Eval(context),
        "X_WC": station.GetOutputPort("camera0.X_WC").Eval(context),
        "K": camera_intrinsics(scenario),
        "layout": layout,
        "q_home": np.asarray(scenario.panda.q_home),
    }
