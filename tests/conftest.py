import pytest

from st3m.sim.params import load_vehicle


@pytest.fixture(scope="session")
def vehicle():
    return load_vehicle()


@pytest.fixture
def made_envs(monkeypatch):
    """The training envs train() builds, in order (HoverVecEnv wrapped to record each)."""
    import st3m.envs.vec as vec

    made = []

    class Spy(vec.HoverVecEnv):
        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            made.append(self)

    monkeypatch.setattr(vec, "HoverVecEnv", Spy)
    return made
