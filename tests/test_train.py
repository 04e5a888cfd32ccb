import json

import pytest

from st3m.cli.main import main
from st3m.train.curriculum import Curriculum, default_threshold

pytest.importorskip("stable_baselines3")

pytestmark = pytest.mark.slow  # training runs


def test_threshold_is_a_fraction_of_the_perfect_episode():
    assert default_threshold(1000) == pytest.approx(0.65 * 1000 * 3.0)


def test_curriculum_raises_k_exactly_when_the_threshold_is_crossed():
    c = Curriculum(k_max=3, threshold=100.0, window=4)
    for r in (200, 200, 200):  # window not full yet
        c.add_episode(r, 0)
        assert not c.maybe_advance(0)
    c.add_episode(99.0, 0)  # mean 149.75 >= 100 -> advance
    assert c.maybe_advance(10) and c.k == 1
    for _ in range(4):
        c.add_episode(99.9, 1)  # mean just below the threshold
    assert not c.maybe_advance(20) and c.k == 1
    c.add_episode(100.4, 1)  # window slides: mean = (99.9 * 3 + 100.4) / 4 = 100.025
    assert c.maybe_advance(30) and c.k == 2
    # returns of the previous level are not counted for the next one
    assert not c.maybe_advance(31)
    for _ in range(4):
        c.add_episode(1e6, 2)
    assert c.maybe_advance(40) and c.k == 3 and c.done
    c.add_episode(1e6, 3)
    assert not c.maybe_advance(50) and c.k == 3  # never beyond K
    assert c.history == [(10, 1), (30, 2), (40, 3)]
    assert Curriculum.from_state_dict(c.state_dict()).history == c.history


def test_curriculum_ignores_episodes_that_started_at_another_level():
    c = Curriculum(k_max=3, threshold=100.0, window=3, k=1)
    for _ in range(10):  # in flight when k was raised to 1: not counted, however good
        assert not c.add_episode(1e6, 0)
    assert not c.maybe_advance(5) and c.mean_return is None
    assert c.add_episode(150.0, 1) and c.add_episode(150.0, 1)
    assert not c.add_episode(1e6, 0) and not c.add_episode(1e6, 2.0)
    assert not c.maybe_advance(6)  # two episodes of k = 1: the window is not full
    c.add_episode(-0.03, 1)  # mean 99.99: just below
    assert not c.maybe_advance(7) and c.k == 1
    c.add_episode(0.03, 1)  # window (150, -0.03, 0.03): mean 49.99
    assert not c.maybe_advance(8)
    for r in (150.0, 150.0):
        c.add_episode(r, 1.0)  # window (0.03, 150, 150): mean 100.01, crosses it
    assert c.maybe_advance(9) and c.k == 2 and c.history == [(9, 2)]


def test_the_callback_feeds_the_curriculum_episodes_by_their_starting_k(tmp_path):
    from st3m.train.run import _make_callback, quick_config

    cur = Curriculum(k_max=2, threshold=100.0, window=3, k=1)
    cb = _make_callback(quick_config(window=3), tmp_path, cur, show_progress=False)

    def ep(r, k):
        return {"episode": {"r": r, "l": 10, "t": 0.0}, "mean_distance": 1.0, "crashed": False, "k_start": k}

    cb.locals = {"infos": [ep(1e6, 0.0)] * 5 + [{}, ep(150.0, 1.0), ep(150.0, 1.0)]}
    assert cb._on_step()
    assert not cur.maybe_advance(100) and cur.mean_return == 150.0  # the stale k = 0 episodes are ignored
    cb.locals = {"infos": [ep(0.0, 1.0), ep(1e6, 0.0)]}
    cb._on_step()
    assert cur.maybe_advance(200) and cur.k == 2  # the window of k = 1 episodes: mean 100
    cb._on_training_end()


def test_the_vec_env_tags_each_episode_with_the_k_at_its_first_step():
    import numpy as np

    from st3m.envs.task import TaskConfig
    from st3m.envs.vec import HoverVecEnv
    from st3m.sim.params import load_vehicle

    env = HoverVecEnv(load_vehicle(None), 2, TaskConfig(max_steps=4), seed=1)
    env.reset()
    env.k = 3.0  # before the first step: these episodes start at k = 3
    tags = []
    for step in range(12):
        if step == 2:
            env.k = 5.0  # raised in flight: the episodes under way keep k = 3
        env.step_async(np.zeros((2, 5), dtype=np.float32))
        infos = env.step_wait()[3]
        tags += [(step, i["k_start"]) for i in infos if "episode" in i]
    assert tags == [(3, 3.0), (3, 3.0), (7, 5.0), (7, 5.0), (11, 5.0), (11, 5.0)]


def test_training_smoke_run_through_the_cli(tmp_path):
    out = tmp_path / "run"
    args = ["train", "--timesteps", "4096", "--n-envs", "16", "--out", str(out), "--quiet", "--seed", "3"]
    assert main(args) == 0
    for f in ("final_model.zip", "config.json", "vehicle.toml", "progress.csv"):
        assert (out / f).is_file(), f
    meta = json.loads((out / "config.json").read_text())
    assert meta["vehicle_name"] == "st3m-paper-trirotor"
    assert meta["timesteps_done"] >= 4096
    assert len((out / "progress.csv").read_text().splitlines()) >= 2
    assert list((out / "tb").iterdir())  # TensorBoard event files
    # a second run into the same folder is refused, not overwritten
    assert main(args) == 2


def test_same_seed_same_result(tmp_path):
    from stable_baselines3 import PPO

    for name in ("a", "b"):
        assert main(["train", "--timesteps", "2048", "--n-envs", "8", "--out", str(tmp_path / name),
                     "--quiet", "--seed", "5"]) == 0  # fmt: skip
    pa = PPO.load(tmp_path / "a" / "final_model.zip", device="cpu").policy.state_dict()
    pb = PPO.load(tmp_path / "b" / "final_model.zip", device="cpu").policy.state_dict()
    for key in pa:
        assert (pa[key] == pb[key]).all(), key


def test_resume_from_a_checkpoint(tmp_path):
    out = tmp_path / "run"
    assert main(["train", "--timesteps", "2048", "--n-envs", "8", "--out", str(out), "--quiet"]) == 0
    out2 = tmp_path / "resumed"
    assert main(["train", "--timesteps", "2048", "--n-envs", "8", "--out", str(out2), "--quiet",
                 "--resume", str(out / "final_model.zip")]) == 0  # fmt: skip
    meta = json.loads((out2 / "config.json").read_text())
    assert meta["resumed_from"].endswith("final_model.zip")
    assert meta["timesteps_done"] >= 4096


def test_resume_uses_the_seed_it_is_given(tmp_path):
    # PPO.load restores the checkpoint's seed; a resumed run must use --seed: same seed, same result,
    # another seed, another result
    from stable_baselines3 import PPO

    out = tmp_path / "run"
    assert main(["train", "--timesteps", "1024", "--n-envs", "8", "--out", str(out), "--quiet"]) == 0
    weights = {}
    for name, seed in (("a", 3), ("b", 3), ("c", 4)):
        ckpt = str(out / "final_model.zip")
        assert main(["train", "--timesteps", "1024", "--n-envs", "8", "--out", str(tmp_path / name),
                     "--quiet", "--seed", str(seed), "--resume", ckpt]) == 0  # fmt: skip
        sd = PPO.load(tmp_path / name / "final_model.zip", device="cpu").policy.state_dict()
        weights[name] = sd["action_net.weight"]
    assert (weights["a"] == weights["b"]).all()
    assert not (weights["a"] == weights["c"]).all()


def _activation(zip_path):
    """The class names of the hidden activations of the policy in ``zip_path``."""
    import torch
    from stable_baselines3 import PPO

    net = PPO.load(zip_path, device="cpu").policy.mlp_extractor.policy_net
    return {type(m).__name__ for m in net.modules() if isinstance(m, torch.nn.Tanh)}


def test_resume_keeps_the_runs_settings_unless_told_otherwise(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--timesteps", "1024", "--n-envs", "8", "--out", str(out), "--quiet",
                 "--reward-scale", "0.5", "--tanh-kernel", "torch",
                 "--cruise-max-steps", "1500"]) == 0  # fmt: skip
    out2 = tmp_path / "resumed"
    assert main(["train", "--timesteps", "1024", "--n-envs", "8", "--out", str(out2), "--quiet",
                 "--resume", str(out / "final_model.zip"), "--cruise-max-steps", "1200"]) == 0  # fmt: skip
    cfg = json.loads((out2 / "config.json").read_text())["config"]
    assert (cfg["reward_scale"], cfg["tanh_kernel"], cfg["cruise_max_steps"]) == (0.5, "torch", 1200)
    assert _activation(out2 / "final_model.zip") == {"Tanh"}  # the network computes what is recorded
    # another kernel is refused (PPO.load keeps the checkpoint's network), before anything is written
    out3 = tmp_path / "given"
    args = ["train", "--timesteps", "1024", "--n-envs", "8", "--out", str(out3), "--quiet",
            "--resume", str(out / "final_model.zip"), "--reward-scale", "0.2",
            "--cruise-max-steps", "900", "--tanh-kernel"]  # fmt: skip
    assert main([*args, "sigmoid"]) == 2
    assert "--tanh-kernel torch" in capsys.readouterr().err and not out3.exists()
    # a run older than the final model's sidecar: an unreadable run config is refused (it holds the
    # curriculum's state), before anything is written; removed, the settings given suffice
    (out / "final_model.json").unlink()
    (out / "config.json").write_text("{not json")
    assert main([*args, "torch"]) == 2
    assert "no readable curriculum" in capsys.readouterr().err and not out3.exists()
    (out / "config.json").unlink()
    assert main([*args, "torch"]) == 0
    cfg = json.loads((out3 / "config.json").read_text())["config"]
    assert (cfg["reward_scale"], cfg["tanh_kernel"], cfg["cruise_max_steps"]) == (0.2, "torch", 900)
    assert _activation(out3 / "final_model.zip") == {"Tanh"}


def test_a_resumed_network_keeps_its_kernel_and_the_config_says_so(tmp_path):
    # before, --tanh-kernel torch on a sigmoid checkpoint was recorded in config.json, not applied
    from st3m.errors import St3mError
    from st3m.train.run import quick_config, train

    run = tmp_path / "run"
    train(quick_config(timesteps=512, n_envs=8, tanh_kernel="sigmoid"), run, show_progress=False)
    assert _activation(run / "final_model.zip") == {"SigmoidTanh"}
    with pytest.raises(St3mError, match="kernel"):
        train(quick_config(timesteps=512, n_envs=8, tanh_kernel="torch"), tmp_path / "b",
              resume=run / "final_model.zip", show_progress=False)  # fmt: skip
    assert not (tmp_path / "b").exists()
    assert main(["train", "--timesteps", "512", "--n-envs", "8", "--out", str(tmp_path / "c"), "--quiet",
                 "--resume", str(run / "final_model.zip")]) == 0  # fmt: skip
    assert json.loads((tmp_path / "c" / "config.json").read_text())["config"]["tanh_kernel"] == "sigmoid"
    assert _activation(tmp_path / "c" / "final_model.zip") == {"SigmoidTanh"}


def test_resume_of_a_run_older_than_the_settings_continues_it_as_it_was(tmp_path):
    from st3m.errors import St3mError
    from st3m.train.run import TrainConfig, resume_settings

    run = tmp_path / "old"
    (run / "checkpoints").mkdir(parents=True)
    (run / "config.json").write_text(json.dumps({"config": {"k_max": 10}}))  # the fields did not exist
    old = resume_settings(run / "checkpoints" / "k_03.zip")
    assert old == {"reward_scale": 1.0, "cruise_max_steps": 1000}
    assert old != {k: getattr(TrainConfig(), k) for k in old}  # today's defaults differ
    assert resume_settings(tmp_path / "loose.zip") == {}  # no run folder: nothing carried over
    for bad in ("{not json", '{"config": [1, 2]}', "{}"):
        (run / "config.json").write_text(bad)
        with pytest.raises(St3mError, match="not an st3m run config"):
            resume_settings(run / "final_model.zip")


def test_resume_from_a_final_model_continues_its_curriculum(tmp_path):
    # a direct run ends at k = K; resumed from final_model.zip (no k_XX.json sidecar) it must stay at
    # K, not restart the curriculum at k = 0
    out = tmp_path / "run"
    assert main(["train", "--timesteps", "1024", "--n-envs", "8", "--out", str(out), "--quiet",
                 "--direct", "--k-max", "2"]) == 0  # fmt: skip
    out2 = tmp_path / "resumed"
    assert main(["train", "--timesteps", "1024", "--n-envs", "8", "--out", str(out2), "--quiet",
                 "--k-max", "2", "--resume", str(out / "final_model.zip")]) == 0  # fmt: skip
    cur = json.loads((out2 / "config.json").read_text())["curriculum"]
    assert cur["k"] == 2 and cur["history"] == []


def test_resume_curriculum_sources_and_bad_state(tmp_path):
    from st3m.errors import St3mError
    from st3m.train.curriculum import Curriculum
    from st3m.train.run import resume_curriculum

    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    state = Curriculum(k_max=10, threshold=1950.0, window=100, k=7).state_dict()
    (run / "config.json").write_text(json.dumps({"config": {}, "curriculum": state}))
    assert resume_curriculum(run / "final_model.zip").k == 7  # the run config's final state
    side = run / "checkpoints" / "k_03.json"
    side.write_text(json.dumps({"curriculum": {**state, "k": 3}, "timesteps": 100}))
    assert resume_curriculum(run / "checkpoints" / "k_03.zip").k == 3  # the sidecar
    assert resume_curriculum(run / "checkpoints" / "k_04.zip") is None  # neither: start at k = 0
    (run / "config.json").write_text(json.dumps({"config": {}}))  # a run that has not finished
    assert resume_curriculum(run / "final_model.zip") is None
    for bad in ("{not json", '{"curriculum": [1]}', '{"curriculum": {"k": 1}}'):
        side.write_text(bad)
        with pytest.raises(St3mError, match="no readable curriculum"):
            resume_curriculum(run / "checkpoints" / "k_03.zip")


def test_resume_from_missing_checkpoint_is_a_clear_error(tmp_path, capsys):
    assert main(["train", "--timesteps", "64", "--out", str(tmp_path / "r"), "--quiet",
                 "--resume", str(tmp_path / "nope.zip")]) == 2  # fmt: skip
    assert "not found" in capsys.readouterr().err


@pytest.mark.parametrize("k_max, direct, cruise", [(0, False, False), (2, True, True), (2, False, False)])
def test_cruise_episodes_join_only_at_k_equals_K(tmp_path, made_envs, k_max, direct, cruise):
    """A hover-only run (K = 0) never gets moving targets; a run at k = K does; k < K does not."""
    from st3m.train.run import quick_config, train

    cfg = quick_config(k_max=k_max, direct=direct, timesteps=512, n_envs=8, seed=1)
    train(cfg, tmp_path / "run", show_progress=False)
    assert made_envs and made_envs[0].cruise_enabled is cruise


def test_a_check_that_passes_stops_training_early(tmp_path):
    from st3m.train.run import quick_config, train

    seen = []

    def check(model, steps):
        seen.append(steps)
        return len(seen) == 2  # "passes" at the second check

    cfg = quick_config(timesteps=64 * 8 * 10, n_envs=8, n_steps=64, seed=2)
    train(cfg, tmp_path / "run", show_progress=False, check=check, check_every=1024)
    meta = json.loads((tmp_path / "run" / "config.json").read_text())
    assert seen == [1024, 2048]  # after the first rollout past each multiple of check_every
    # stopped at the next environment step after the passing check, far short of the 5,120 budget
    assert 2048 <= meta["timesteps_done"] <= 2048 + cfg.n_envs


def test_bench_train_reports_its_checks(made_envs):
    from st3m.train.bench import FIRST_WAVE, bench_train
    from st3m.train.run import TrainConfig

    r = bench_train(timesteps=2048, n_envs=8, n_steps=64, check_every=1024)
    for run in (r, r["baseline"]):
        assert [c["timesteps"] for c in run["checks"]] == [1024, 2048]
        assert all(0 <= c["successes"] <= 100 and c["train_wall_s"] > 0 for c in run["checks"])
        assert run["steps_per_s"] > 0 and run["timesteps"] == 2048
        assert (run["passed_at_timesteps"] is None) == (not any(c["passed"] for c in run["checks"]))
    assert r["baseline_steps_per_s"] == r["baseline"]["steps_per_s"]
    assert r["speedup"] == r["steps_per_s"] / r["baseline_steps_per_s"]
    # the baseline ran the first wave's settings (the caller's overrides on top), the default run today's
    assert r["baseline"]["config"]["n_epochs"] == FIRST_WAVE["n_epochs"]
    assert r["baseline"]["config"]["batch_size"] == FIRST_WAVE["batch_size"]
    assert r["config"]["n_epochs"] == TrainConfig().n_epochs
    assert [e.num_envs for e in made_envs] == [8, 8]


def test_ppo_sees_the_scaled_reward_and_the_logs_the_raw_one():
    import numpy as np

    from st3m.envs.task import TaskConfig
    from st3m.envs.vec import HoverVecEnv
    from st3m.sim.params import load_vehicle

    vehicle = load_vehicle(None)
    out = {}
    for scale in (1.0, 0.1):
        env = HoverVecEnv(vehicle, 4, TaskConfig(max_steps=20), seed=7, reward_scale=scale)
        env.seed(7)
        env.reset()
        rews, eps = [], []
        for _ in range(20):
            env.step_async(np.zeros((4, 5), dtype=np.float32))
            _, r, _, infos = env.step_wait()
            rews.append(r)
            eps += [i["episode"]["r"] for i in infos if "episode" in i]
        out[scale] = (np.array(rews), eps)
    assert np.allclose(out[0.1][0], 0.1 * out[1.0][0])
    assert len(out[1.0][1]) == 4 and out[0.1][1] == out[1.0][1]  # episode returns: unscaled
    assert out[1.0][1][0] == pytest.approx(out[1.0][0][:, 0].sum())


@pytest.mark.parametrize("scale", [0.0, -1.0, float("nan")])
def test_a_bad_reward_scale_is_refused(tmp_path, scale):
    from st3m.errors import St3mError
    from st3m.train.run import quick_config, train

    with pytest.raises(St3mError, match="reward_scale"):
        train(quick_config(timesteps=64, n_envs=8, reward_scale=scale), tmp_path / "run", show_progress=False)
    assert not (tmp_path / "run").exists()  # refused before anything is written


def test_the_hidden_activation_is_tanh_value_and_gradient():
    import torch

    from st3m.train.policy import SigmoidTanh

    x = torch.linspace(-12.0, 12.0, 20001, requires_grad=True)
    y = SigmoidTanh()(x)
    y.sum().backward()
    assert torch.allclose(y, torch.tanh(x), atol=3e-7)
    assert torch.allclose(x.grad, 1.0 - torch.tanh(x.detach()) ** 2, atol=1e-6)
    assert isinstance(SigmoidTanh(), torch.nn.Tanh)  # what the exporter recognises


def test_tanh_kernel_choice(tmp_path):
    import torch

    from st3m.errors import St3mError
    from st3m.train.policy import SigmoidTanh, policy_kwargs
    from st3m.train.run import quick_config, train

    assert policy_kwargs()["activation_fn"] is SigmoidTanh
    assert policy_kwargs("torch")["activation_fn"] is torch.nn.Tanh  # how the shipped run was trained
    with pytest.raises(St3mError, match="tanh kernel"):
        train(quick_config(timesteps=64, n_envs=8, tanh_kernel="relu"), tmp_path / "run", show_progress=False)
    assert not (tmp_path / "run").exists()


def test_cruise_episode_length_reaches_the_env(tmp_path, made_envs):
    from st3m.errors import St3mError
    from st3m.train.run import TrainConfig, quick_config, train

    train(quick_config(timesteps=512, n_envs=8, cruise_max_steps=1500), tmp_path / "a", show_progress=False)
    assert (
        made_envs[0].task.cfg.cruise_max_steps == 1500
        and made_envs[0].task.cfg.max_steps == TrainConfig().max_steps
    )
    with pytest.raises(St3mError, match="cruise_max_steps"):
        train(quick_config(timesteps=64, n_envs=8, cruise_max_steps=0), tmp_path / "b", show_progress=False)
