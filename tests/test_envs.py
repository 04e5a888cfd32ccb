import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import st3m.envs  # noqa: F401  (registers st3m/Hover-v0)
from st3m.envs.observation import OBS_DIM, OBS_HIGH, OBS_LOW, build_observation
from st3m.envs.reward import hover_reward
from st3m.envs.task import HoverTask, TaskConfig
from st3m.sim.actions import ActionMap


def test_check_env_passes_without_warnings():
    env = gym.make("st3m/Hover-v0")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)


def test_action_mapping_known_points(vehicle):
    am = ActionMap.from_vehicle(vehicle)
    c = am.to_command(np.array([[-1, 0, 1, -1, 1], [5, -5, 0, 0, 0]]))
    assert np.allclose(c[0], [0, 0.5, 1, vehicle.servo.mu_min, vehicle.servo.mu_max])
    assert np.allclose(c[1], [1, 0, 0.5, 0, 0])  # clipped; mid-travel is 0 deg for the default
    a = np.random.default_rng(0).uniform(-1, 1, (100, 5))
    assert np.allclose(am.to_action(am.to_command(a)), a)


def test_reward_known_values():
    z = np.zeros((1, 3))
    assert hover_reward(np.array([1.0]), z, z, z)[0] == pytest.approx(3.0)
    far = np.array([[0.0, 0.0, 3.0]])
    assert hover_reward(np.array([1.0]), z, z, far)[0] == pytest.approx(
        np.exp(-3.0) + 0.5 * (1 - 3 / 20) + 1.0
    )
    fast = np.array([[100.0, 100.0, 100.0]])
    assert hover_reward(np.array([1.0]), fast, z, z)[0] == pytest.approx(3.0 - 0.2)
    spin = np.array([[100.0, 0.0, 0.0]])
    assert hover_reward(np.array([0.0]), z, spin, far)[0] == pytest.approx(
        np.exp(-3.0) + 0.5 * (1 - 3 / 20) - 0.1 / 3
    )


def test_observation_layout_and_bounds():
    n = 500
    rng = np.random.default_rng(0)
    R = np.tile(np.eye(3), (n, 1, 1))
    obs = build_observation(R, rng.normal(size=(n, 3)) * 100, rng.normal(size=(n, 3)) * 100,
                            rng.normal(size=(n, 3)) * 100, rng.uniform(-1, 1, (n, 5)))  # fmt: skip
    assert obs.shape == (n, OBS_DIM) and obs.dtype == np.float32
    assert np.all(obs >= OBS_LOW) and np.all(obs <= OBS_HIGH)
    small = build_observation(R[:1], np.array([[1.0, 0, 0]]), np.zeros((1, 3)), np.array([[0, 0, -2.0]]),
                              np.zeros((1, 5)))  # fmt: skip
    assert small[0, 6] == pytest.approx(0.25, rel=1e-3)  # 0.25 sigma(V) ~ V / 4 near zero
    assert small[0, 14] == pytest.approx(0.25 * 10 * np.tanh(-0.2), rel=1e-6)  # soft clip at 10 m


def test_curriculum_target_moves_only_when_k_positive(vehicle):
    cfg = TaskConfig(cycle_steps=10, hover_fraction=0.0)
    task = HoverTask(vehicle, 8, cfg, seed=0)
    task.reset()
    t0 = task.target.copy()
    for _ in range(30):
        task.step(np.tile(task.trim_action, (8, 1)))
    assert np.array_equal(task.target, t0)
    task.k = 3.0
    for _ in range(30):
        task.step(np.tile(task.trim_action, (8, 1)))
    moved = np.abs(task.target - t0)
    assert np.all(moved.max(axis=1) > 0)
    assert np.all(moved <= 3.0 * 3 + 1e-9)  # at most 3 cycles of <= k per axis


def test_fixed_target_episodes_keep_their_target(vehicle):
    task = HoverTask(vehicle, 64, TaskConfig(cycle_steps=10, hover_fraction=0.25, k=3.0), seed=1)
    task.reset()
    t0 = task.target.copy()
    for _ in range(25):
        task.step(np.tile(task.trim_action, (64, 1)))
    moved = np.abs(task.target - t0).max(axis=1) > 0
    assert np.array_equal(moved, ~task.fixed_target)
    assert 0 < task.fixed_target.sum() < 64


def test_randomized_task_is_reproducible(vehicle):
    a = HoverTask(vehicle, 16, TaskConfig(randomize=True), seed=3)
    b = HoverTask(vehicle, 16, TaskConfig(randomize=True), seed=3)
    oa, ob = a.reset(), b.reset()
    assert np.array_equal(oa, ob)
    act = np.random.default_rng(0).uniform(-0.2, 0.2, (16, 5))
    for _ in range(20):
        ra = a.step(act)
        rb = b.step(act)
    assert np.array_equal(ra[0], rb[0]) and np.array_equal(ra[1], rb[1])
    assert not np.allclose(a.ptable[:, 0], a.ptable[0, 0])  # masses differ


def test_crash_terminates(vehicle):
    task = HoverTask(vehicle, 2, seed=0)
    task.reset()
    off = np.full((2, 5), -1.0)  # motors off: it falls
    for _ in range(300):
        _, rew, term, _, _ = task.step(off)
        if term.all():
            break
    assert term.all()
    assert np.all(rew < 0)


def test_vec_env_resets_finished_vehicles_and_reports_episodes(vehicle):
    pytest.importorskip("stable_baselines3")
    from st3m.envs.vec import HoverVecEnv

    env = HoverVecEnv(vehicle, 4, TaskConfig(max_steps=5), seed=0)
    env.reset()
    for _ in range(4):
        _, _, done, infos = env.step(np.zeros((4, 5), dtype=np.float32))
        assert not done.any()
    obs, _, done, infos = env.step(np.zeros((4, 5), dtype=np.float32))
    assert done.all()
    assert all(i["episode"]["l"] == 5 and "terminal_observation" in i for i in infos)
    assert np.all(env.task.steps == 0)


def test_cruise_episodes_chase_a_hover_point_moving_north(vehicle):
    cfg = TaskConfig(hover_fraction=0.0, cruise_fraction=1.0, cruise_speed_m_s=(6.0, 6.0),
                     cruise_accel_m_s2=2.0, cruise_start_s=1.0)  # fmt: skip
    task = HoverTask(vehicle, 4, cfg, seed=0)
    task.reset()
    act = np.tile(task.trim_action, (4, 1))
    t0 = task.target.copy()
    for _ in range(100):
        task.step(act)
    assert np.array_equal(task.target, t0)  # not enabled before the curriculum reaches K
    task.cruise_enabled = True
    task.reset()
    t0 = task.target.copy()
    for _ in range(600):  # 6 s: waits 1 s, accelerates for 3 s, cruises 2 s at 6 m/s
        task.step(act)
    moved = task.target - t0
    assert np.allclose(moved[:, 1:], 0.0)
    expect = 0.5 * 2.0 * 3.0**2 + 6.0 * 2.0  # 9 m accelerating + 12 m cruising
    assert np.allclose(moved[:, 0], expect, atol=0.1)
    assert np.allclose(task.target_speed, 6.0)


def test_flying_start_cruise_episodes_begin_at_the_cruise_speed(vehicle):
    from st3m.sim.frames import rotmat

    cfg = TaskConfig(hover_fraction=0.0, cruise_fraction=1.0, cruise_flying_fraction=1.0,
                     cruise_speed_m_s=(10.0, 10.0), start_speed_m_s=0.0)  # fmt: skip
    task = HoverTask(vehicle, 4, cfg, seed=0)
    task.cruise_enabled = True
    task.reset()
    v_ned = np.einsum("nij,nj->ni", rotmat(task.state[:, 6:10]), task.state[:, 3:6])
    assert np.allclose(v_ned, [10.0, 0.0, 0.0], atol=1e-9)  # moving north at speed, whatever the tilt
    t0 = task.target.copy()
    task.step(np.tile(task.trim_action, (4, 1)))
    assert np.allclose(task.target[:, 0] - t0[:, 0], 10.0 * cfg.dt)  # the target does not wait
    plain = HoverTask(vehicle, 4, TaskConfig(hover_fraction=0.0, cruise_fraction=1.0), seed=0)
    plain.cruise_enabled = True
    plain.reset()
    assert not plain.flying.any() and (plain.target_speed == 0).all()  # off by default: a standing start


def test_cruise_episodes_can_last_longer_than_hover_ones(vehicle):
    cfg = TaskConfig(max_steps=20, cruise_max_steps=50, hover_fraction=0.0, cruise_fraction=0.5)
    task = HoverTask(vehicle, 64, cfg, seed=2)
    task.cruise_enabled = True
    task.reset()
    cruising = task.cruising.copy()
    assert cruising.any() and not cruising.all()
    act = np.tile(task.trim_action, (64, 1))
    for k in range(1, 51):
        _, _, term, trunc, _ = task.step(act)
        ok = ~term
        if k == 20:
            assert (trunc[ok] == ~cruising[ok]).all()  # the hover-point episodes end at max_steps
        elif k == 50:
            assert trunc[ok & cruising].all()  # the cruise ones at cruise_max_steps
        elif k < 20:
            assert not trunc.any()
    assert (HoverTask(vehicle, 2, TaskConfig(max_steps=30), seed=0).limit == 30).all()  # default: T


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action_is_refused_and_changes_nothing(bad):
    # before: np.clip kept NaN, the plant replaced it by 0 (motors off) and obs[15:20] was NaN
    from st3m.errors import St3mError

    env = gym.make("st3m/Hover-v0").unwrapped
    env.reset(seed=0)
    task = env.task
    state, steps, prev = task.state.copy(), task.steps.copy(), task.prev_action.copy()
    for action in (np.full(5, bad, dtype=np.float32), np.array([0, 0, bad, 0, 0], dtype=np.float32)):
        with pytest.raises(St3mError, match="non-finite action"):
            env.step(action)
    assert np.array_equal(task.state, state) and np.array_equal(task.steps, steps)
    assert np.array_equal(task.prev_action, prev)
    obs, *_ = env.step(np.zeros(5, dtype=np.float32))  # still usable
    assert env.observation_space.contains(obs)


def test_vec_env_refuses_a_non_finite_action(vehicle):
    pytest.importorskip("stable_baselines3")
    from st3m.envs.vec import HoverVecEnv
    from st3m.errors import St3mError

    env = HoverVecEnv(vehicle, 3, seed=0)
    env.reset()
    a = np.zeros((3, 5), dtype=np.float32)
    a[1, 3] = np.nan
    with pytest.raises(St3mError, match=r"vehicle\(s\) \[1\]"):
        env.step(a)


def test_observation_of_a_nan_state_is_nan_not_an_exception():
    """A diverged vehicle's NaN state reaches the observation as NaN (as the numpy builder did)."""
    from st3m.envs.observation import build_observation

    rot, zero, prev = np.tile(np.eye(3), (2, 1, 1)), np.zeros((2, 3)), np.zeros((2, 5))
    obs = build_observation(rot, zero, np.full((2, 3), np.nan), zero, prev)
    assert np.isnan(obs[:, 9:12]).all() and np.isfinite(obs[:, :9]).all()
