import pytest

from st3m.sim.params import load_vehicle


@pytest.fixture(scope="session")
def vehicle():
    return load_vehicle()


@pytest.fixture
def spy(monkeypatch):
    """``spy(module, "Class")`` -> the list of instances of ``module.Class`` made from then on."""

    def watch(module, name: str) -> list:
        made = []

        class Spy(getattr(module, name)):
            def __init__(self, *a, **kw):
                super().__init__(*a, **kw)
                made.append(self)

        monkeypatch.setattr(module, name, Spy)
        return made

    return watch


@pytest.fixture
def made_envs(spy):
    """The training envs train() builds, in order."""
    import st3m.envs.vec as vec

    return spy(vec, "HoverVecEnv")
