"""The tracking task's asymmetric critic: privileged inputs for the value function only, the exported
actor unchanged (observation v2, 32 floats, export parity)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from st3m.envs.observation import OBS2_DIM, OBS2_LAYOUT
from st3m.envs.track_privileged import PRIV_DIM, privileged_features
from st3m.envs.track_task import TrackConfig, TrackTask
from st3m.sim.params import load_vehicle


def _tasks(randomize: bool, n: int = 6, seed: int = 3):
    veh = load_vehicle()
    plain = TrackTask(veh, n, TrackConfig(randomize=randomize), seed=seed)
    priv = TrackTask(veh, n, TrackConfig(randomize=randomize, privileged=True), seed=seed)
    return plain, priv


@pytest.mark.parametrize("randomize", [False, True])
def test_privileged_part_is_appended_and_the_actor_part_is_observation_v2(randomize):
    plain, priv = _tasks(randomize)
    a, b = plain.reset(), priv.reset()
    assert a.shape == (6, OBS2_DIM) and b.shape == (6, OBS2_DIM + PRIV_DIM) and priv.obs_dim == 63
    np.testing.assert_array_equal(b[:, :OBS2_DIM], a)  # same draws: the privileged part draws nothing
    act = np.tile(plain.trim_action, (6, 1))
    for _ in range(5):
        a, ra, *_ = plain.step(act)
        b, rb, *_ = priv.step(act)
    if not randomize:  # with noise on, the estimate's draws are the same too, so still equal
        np.testing.assert_array_equal(ra, rb)
    np.testing.assert_array_equal(b[:, :OBS2_DIM], a)
    assert np.isfinite(b).all()


def test_privileged_features_known_answers():
    _, t = _tasks(randomize=False, n=2)
    t.reset()
    t.mem.psi[:] = [0.0, math.pi / 2]  # the second vehicle's yaw frame faces east
    t.plant.state[:, 0:3] = t.ref_now() - np.array([1.0, 0.0, 0.0])  # 1 m south of the reference
    t.refs[:, :] = t.refs[:, :1]  # a held reference ...
    t.refs[:, 50:] += np.array([0.0, 2.0, 0.0])  # ... that jumps 2 m east at 0.5 s
    p = privileged_features(t)
    e = 2.5 * math.tanh(0.1)
    np.testing.assert_allclose(p[0, 0:3], [e, 0, 0], atol=1e-6)  # ahead in the north-facing frame
    np.testing.assert_allclose(p[1, 0:3], [0, -e, 0], atol=1e-6)  # to the left in the east-facing one
    np.testing.assert_allclose(p[0, 23:29], [0, 0.2, 0, 0, 0.2, 0], atol=1e-6)  # preview +0.5 s, +1 s
    np.testing.assert_allclose(p[1, 23:29], [0.2, 0, 0, 0.2, 0, 0], atol=1e-6)
    assert p[0, 29] == 1.0 and p[0, 30] == t.level
    np.testing.assert_array_equal(p[:, 6:23], 0.0)  # no randomisation: nominal world, no wind
    t.steps[:] = t.cfg.max_steps
    assert privileged_features(t)[0, 29] == 0.0


def test_privileged_world_terms_are_the_draws():
    _, t = _tasks(randomize=True, n=64)
    t.reset()
    p = privileged_features(t)
    np.testing.assert_allclose(p[:, 9], t.plant.latency / 3.0, atol=1e-6)
    assert np.abs(p[:, 10:17]).max() <= 1.0 + 1e-6 and np.abs(p[:, 10:17]).max() > 0.5
    mass = t.plant.ptable[:, 0] / t.plant.base_ptable[:, 0] - 1.0
    np.testing.assert_allclose(p[:, 10], mass / 0.1, atol=1e-5)
    np.testing.assert_allclose(np.hypot(p[:, 6], p[:, 7]), np.hypot(*t.plant.wind[:, :2].T) / 3.0, atol=1e-5)


sb3 = pytest.importorskip("stable_baselines3")


def _asym_model(seed: int = 0):
    import torch
    from stable_baselines3 import PPO

    from st3m.envs.track_vec import TrackVecEnv
    from st3m.train.asym import AsymmetricActorCriticPolicy
    from st3m.train.policy import policy_kwargs

    env = TrackVecEnv(load_vehicle(), 4, TrackConfig(privileged=True), seed=seed)
    kw = policy_kwargs("sigmoid")
    kw["net_arch"] = {"pi": [16, 16], "vf": [24, 24]}
    kw["actor_dim"] = OBS2_DIM
    m2 = PPO(AsymmetricActorCriticPolicy, env, n_steps=16, batch_size=64, seed=seed, device="cpu",
             policy_kwargs=kw)  # fmt: skip
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():  # perturb the weights so the actions are non-trivial (some saturate)
        for p in m2.policy.parameters():
            p.add_(torch.randn(p.shape, generator=g) * 0.5)
    return m2, env


def test_actor_reads_observation_v2_only_and_critic_reads_all():
    import torch

    m, env = _asym_model()
    pol = m.policy
    assert pol.observation_space.shape == (OBS2_DIM + PRIV_DIM,) and pol.actor_obs_dim == OBS2_DIM
    assert pol.mlp_extractor.policy_net[0].in_features == OBS2_DIM
    assert pol.mlp_extractor.value_net[0].in_features == OBS2_DIM + PRIV_DIM
    obs = env.reset()
    other = obs.copy()
    other[:, OBS2_DIM:] = np.random.default_rng(0).uniform(-3, 3, (4, PRIV_DIM))
    a1, _ = m.predict(obs, deterministic=True)
    a2, _ = m.predict(other, deterministic=True)
    a3, _ = m.predict(obs[:, :OBS2_DIM], deterministic=True)  # actor-only input: zero-padded
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(a1, a3)
    with torch.no_grad():
        v1 = pol.predict_values(torch.as_tensor(obs))
        v2 = pol.predict_values(torch.as_tensor(other))
    assert not torch.allclose(v1, v2)  # the privileged part moves the value


def test_asymmetric_actor_exports_observation_v2_with_parity(tmp_path):
    pytest.importorskip("onnx")
    from st3m.control.onnx_policy import OnnxPolicy
    from st3m.export.onnx import check_observations, export_onnx
    from st3m.export.weights import actor_obs_dim, load_policy

    m, _ = _asym_model(1)
    assert actor_obs_dim(m.policy) == OBS2_DIM
    pw, _ = load_policy(m)
    assert pw.obs_dim == OBS2_DIM and pw.metadata["st3m.obs_layout"] == OBS2_LAYOUT
    np.testing.assert_array_equal(pw.weights[0], m.policy.mlp_extractor.policy_net[0].weight.detach().numpy())
    res = export_onnx(m, tmp_path, weights=pw)  # verifies onnxruntime against PyTorch
    assert res["max_abs_diff"] < 1e-5
    pol = OnnxPolicy(res["path"], expected_layout=OBS2_LAYOUT)
    assert pol.obs_dim == OBS2_DIM
    obs = check_observations(dim=OBS2_DIM)[9:]  # the finite points
    cmd = pol.command(obs)
    assert (np.abs(cmd - pw.command(obs)) < 1e-4).all()
    lo, hi = pw.action_map.command_low, pw.action_map.command_high
    assert ((cmd <= lo + 1e-6) | (cmd >= hi - 1e-6)).any() and ((cmd > lo + 1e-3) & (cmd < hi - 1e-3)).any()


@pytest.mark.slow
def test_asymmetric_c_header_parity(tmp_path):
    import shutil

    if shutil.which("gcc") is None:
        pytest.skip("no gcc")
    from st3m.export.c_header import export_c
    from st3m.export.weights import load_policy

    m, _ = _asym_model(2)
    pw, _ = load_policy(m)
    res = export_c(m, tmp_path, weights=pw)  # compiles the header and checks it against the policy
    assert "ST3M_POLICY_OBS_DIM 32" in (tmp_path / "st3m_policy.h").read_text()
    assert res["c_max_abs_diff"] < 1e-5 and res["c_checked_with"]


def test_tiny_training_with_the_asymmetric_critic_exports_v2(tmp_path):
    from st3m.export.weights import load_policy
    from st3m.train.track import track_config, train_track

    cfg = track_config(timesteps=1024, n_envs=8, n_steps=64, batch_size=256, n_epochs=1,
                       asymmetric_critic=True, checkpoint_every=0)  # fmt: skip
    final = train_track(cfg, tmp_path / "run", show_progress=False)
    meta = json.loads((tmp_path / "run" / "config.json").read_text())
    assert meta["config"]["asymmetric_critic"] is True and meta["timesteps_done"] >= 1024
    pw, model = load_policy(tmp_path / "run")  # PPO.load rebuilds the asymmetric policy
    assert type(model.policy).__name__ == "AsymmetricActorCriticPolicy" and final.is_file()
    assert pw.obs_dim == OBS2_DIM and pw.metadata["st3m.obs_layout"] == OBS2_LAYOUT


def test_cli_refuses_the_asymmetric_critic_for_the_hover_task(tmp_path, capsys):
    from st3m.cli.main import main

    assert main(["train", "--task", "hover", "--asymmetric-critic", "--out", str(tmp_path / "r")]) == 2
    assert "for --task track" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_track_recipe_is_direct_and_curriculum_restores_the_envelope_growth(tmp_path):
    from st3m.cli.main import main
    from st3m.train.track import TrackTrainConfig

    assert TrackTrainConfig().direct is True and TrackTrainConfig().asymmetric_critic is False
    base = ["train", "--task", "track", "--timesteps", "512", "--n-envs", "8", "--quiet"]
    for flags, direct, level in (([], True, 1.0), (["--curriculum"], False, 0.0), (["--direct"], True, 1.0)):
        out = tmp_path / f"r{len(flags)}{direct}"
        assert main([*base, "--out", str(out), *flags]) == 0
        meta = json.loads((out / "config.json").read_text())
        assert meta["config"]["direct"] is direct and meta["level"] == level
