"""Known answers of the batched tasks: the compiled task step equals the numpy one it replaced.

``tests/data/task_kat.npz`` holds what the numpy implementation of :class:`HoverTask` and
:class:`TrackTask` (before the fused kernels) produced on fixed seeds and a fixed action sequence:
randomisation on (latency, gusts, estimate noise), the target random walk, cruise and flying
starts, crashes and resets. The physics is the same compiled kernel, so states agree to rounding;
observations are float32. Regenerate only when the task's meaning changes on purpose:
``PYTHONPATH=python python tests/test_task_kat.py``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from st3m.envs.task import HoverTask, TaskConfig
from st3m.envs.track_task import TrackConfig, TrackTask
from st3m.sim.params import load_vehicle

DATA = Path(__file__).parent / "data" / "task_kat.npz"
STEPS = 240
KEEP = slice(None, None, 20)  # the observations of every 20th step are kept


def _run(task, n: int, seed: int) -> dict[str, np.ndarray]:
    """Step ``task`` STEPS times under actions drawn from ``seed``, resetting finished vehicles."""
    act_rng = np.random.default_rng(seed)
    obs = [task.reset().copy()]
    rew, crashed, trunc, dist = [], [], [], []
    for _ in range(STEPS):
        a = act_rng.uniform(-0.4, 0.4, (n, 5))
        o, r, c, t, info = task.step(a)
        obs.append(o.copy())
        rew.append(r.copy())
        crashed.append(c.copy())
        trunc.append(t.copy())
        dist.append(info["distance"].copy())
        task.reset(np.flatnonzero(c | t))
    obs.append(task.obs.copy())
    return {
        "obs": np.array(obs)[KEEP],
        "obs_last": obs[-1],
        "rew": np.array(rew),
        "crashed": np.array(crashed),
        "truncated": np.array(trunc),
        "distance": np.array(dist),
        "state": task.state.copy(),
    }


def hover_randomized() -> dict[str, np.ndarray]:
    cfg = TaskConfig(randomize=True, k=2.0, cycle_steps=30, max_steps=90, cruise_fraction=0.5,
                     cruise_flying_fraction=0.5)  # fmt: skip
    task = HoverTask(load_vehicle(), 12, cfg, seed=11)
    task.cruise_enabled = True
    out = _run(task, 12, 12)
    out["target"] = task.target.copy()
    return out


def hover_nominal() -> dict[str, np.ndarray]:
    task = HoverTask(load_vehicle(), 3, TaskConfig(k=1.0, cycle_steps=40, max_steps=100), seed=21)
    out = _run(task, 3, 22)
    out["target"] = task.target.copy()
    return out


def track() -> dict[str, np.ndarray]:
    task = TrackTask(load_vehicle(), 6, TrackConfig(level=0.5, max_steps=100), seed=31)
    return _run(task, 6, 32)


CASES = {"hover_randomized": hover_randomized, "hover_nominal": hover_nominal, "track": track}


def _check(name: str) -> None:
    ref = np.load(DATA)
    got = CASES[name]()
    for key, value in got.items():
        want = ref[f"{name}/{key}"]
        assert value.shape == want.shape, (name, key)
        if value.dtype == np.bool_:
            assert np.array_equal(value, want), (name, key)
        else:
            tol = 2e-6 if value.dtype == np.float32 else 1e-9
            np.testing.assert_allclose(value, want, rtol=0, atol=tol, err_msg=f"{name}/{key}")


def test_hover_task_randomized_equals_known_answer():
    _check("hover_randomized")


def test_hover_task_nominal_equals_known_answer():
    _check("hover_nominal")


def test_track_task_equals_known_answer():
    _check("track")


if __name__ == "__main__":
    arrays = {f"{name}/{k}": v for name, fn in CASES.items() for k, v in fn().items()}
    DATA.parent.mkdir(exist_ok=True)
    np.savez_compressed(DATA, **arrays)
    print(f"wrote {DATA}: {len(arrays)} arrays")
