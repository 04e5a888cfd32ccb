import pytest

from st3m.sim.params import load_vehicle


@pytest.fixture(scope="session")
def vehicle():
    return load_vehicle()
