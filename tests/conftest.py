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
