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
