"""``st3m train --task track``: PPO on the tracking task with a progressive envelope curriculum.

The curriculum level (0 .. 1, :func:`st3m.envs.track_ref.envelope_at`) rises by ``level_step`` when,
over the last ``window`` episodes started at the current level, the mean tracking distance is below
``advance_distance_m`` and the crash rate below ``advance_crash_rate`` (the paper's k, generalised to
speed, acceleration and turn rate). ``direct`` (the recipe's default: on the tuning set it tracked
and held hovers better than the curriculum, ``docs/tuning/track_recipe_trials.toml``) trains at
level 1 from the start; ``direct=False`` (``st3m train --task track --curriculum``) grows it.

``asymmetric_critic`` gives the value function privileged inputs (the true state, wind, latency,
the randomised airframe, sensor biases, the reference's next second: :mod:`st3m.envs.
track_privileged`) through :class:`st3m.train.asym.AsymmetricActorCriticPolicy`; the actor, the one
network exported, still reads observation v2 alone, so the export and the layout do not change.

The run folder holds ``config.json`` (the :class:`TrackTrainConfig`, vehicle hash, the curriculum
history, wall and CPU seconds), ``vehicle.toml``, ``progress.csv``, ``checkpoints/latest.zip``
(every ``checkpoint_every`` steps) and ``final_model.zip``;
``st3m export --model RUN`` writes the ONNX and C of the track policy from it.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import time
import uuid
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from st3m import __version__
from st3m.envs.track_task import TrackConfig
from st3m.errors import St3mError
from st3m.sim.params import DEFAULT_VEHICLE, load_vehicle

__all__ = ["TrackTrainConfig", "train_track", "TASK_NAME"]

TASK_NAME = "track"


@dataclass(frozen=True)
class TrackTrainConfig:
    vehicle: str = str(DEFAULT_VEHICLE)
    task: str = TASK_NAME
    direct: bool = True  # level 1 from the start; False: the envelope curriculum
    timesteps: int = 5_000_000
    seed: int = 0
    n_envs: int = 128
    n_steps: int = 64
    batch_size: int = 4096
    n_epochs: int = 5
    learning_rate: float = 5e-4
    learning_rate_final: float = 5e-5
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    max_steps: int = 1200
    level_step: float = 0.2
    window: int = 200
    advance_distance_m: float = 1.0
    advance_crash_rate: float = 0.1
    randomize: bool = True
    torch_threads: int = 1
    reward_scale: float = 0.1
    hidden: tuple[int, ...] = (64, 64)
    critic_hidden: tuple[int, ...] = (128, 128)
    checkpoint_every: int = 500_000  # steps between checkpoints/latest.zip saves (0: none)
    kind_p: tuple[float, float, float, float] = (0.15, 0.6, 0.1, 0.15)  # hover, fly, takeoff, landing
    hold_p: float = 0.0  # share of hover references held at one point all episode (envs.track_ref)
    asymmetric_critic: bool = False  # the critic also sees st3m.envs.track_privileged (the actor: v2 only)


def train_track(cfg: TrackTrainConfig, out: str | Path, show_progress: bool = True) -> Path:
    """Train the tracking policy into run folder ``out``; returns ``final_model.zip``."""
    try:
        import torch
        from stable_baselines3 import PPO
        from stable_baselines3.common.callbacks import BaseCallback
    except ImportError as exc:  # pragma: no cover
        raise St3mError("training needs the [train] extra: pip install -e '.[train]'") from exc
    from st3m.envs.track_vec import TrackVecEnv
    from st3m.train.policy import policy_kwargs

    if not 0 < cfg.level_step <= 1:
        raise St3mError(f"level_step must be in (0, 1], got {cfg.level_step}")
    vehicle = load_vehicle(cfg.vehicle)
    run = Path(out)
    if (run / "final_model.zip").exists():
        raise St3mError(f"{run} already holds a trained model; choose another --out")
    run.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.torch_threads)
    level = 1.0 if cfg.direct else 0.0
    env = TrackVecEnv(vehicle, cfg.n_envs, TrackConfig(max_steps=cfg.max_steps, level=level,
                                                       randomize=cfg.randomize,
                                                       privileged=cfg.asymmetric_critic,
                                                       kind_p=tuple(cfg.kind_p), hold_p=cfg.hold_p),
                      seed=cfg.seed, reward_scale=cfg.reward_scale)  # fmt: skip
    env.seed(cfg.seed)
    kw = policy_kwargs("sigmoid")
    kw["net_arch"] = {"pi": list(cfg.hidden), "vf": list(cfg.critic_hidden)}
    policy: Any = "MlpPolicy"
    if cfg.asymmetric_critic:
        from st3m.envs.observation import OBS2_DIM
        from st3m.train.asym import AsymmetricActorCriticPolicy

        policy, kw["actor_dim"] = AsymmetricActorCriticPolicy, OBS2_DIM

    def lr(progress_remaining: float) -> float:
        return cfg.learning_rate_final + (cfg.learning_rate - cfg.learning_rate_final) * progress_remaining

    model = PPO(policy, env, n_steps=cfg.n_steps, n_epochs=cfg.n_epochs,
                batch_size=min(cfg.batch_size, cfg.n_steps * cfg.n_envs), learning_rate=lr, gamma=cfg.gamma,
                gae_lambda=cfg.gae_lambda, clip_range=cfg.clip_range, policy_kwargs=kw, seed=cfg.seed,
                device="cpu", verbose=0)  # fmt: skip
    meta = {"run_id": uuid.uuid4().hex[:12], "st3m_version": __version__, "task": TASK_NAME,
            "vehicle_name": vehicle.name, "vehicle_file": str(Path(cfg.vehicle).resolve()),
            "vehicle_sha256": vehicle.sha256, "config": asdict(cfg), "history": []}  # fmt: skip
    shutil.copyfile(cfg.vehicle, run / "vehicle.toml")
    t0, c0 = time.time(), time.process_time()

    def write(status: str) -> None:
        meta.update({"status": status, "wall_s": time.time() - t0, "cpu_s": time.process_time() - c0,
                     "timesteps_done": int(model.num_timesteps), "level": env.level})  # fmt: skip
        part = run / "config.json.part"
        part.write_text(json.dumps(meta, indent=2))
        os.replace(part, run / "config.json")

    class Curriculum(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.eps: list[tuple[float, bool]] = []
            self.saves = 0
            self.all: list[tuple[float, float, bool]] = []
            self.f = open(run / "progress.csv", "w", newline="")  # noqa: SIM115
            self.w = csv.writer(self.f)
            self.w.writerow(["timesteps", "wall_s", "cpu_s", "level", "mean_return", "mean_distance",
                             "crash_rate"])  # fmt: skip

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                ep = info.get("episode")
                if ep is not None:
                    self.all.append((ep["r"], info["mean_distance"], info["crashed"]))
                    if info["level_start"] == env.level:
                        self.eps.append((info["mean_distance"], info["crashed"]))
            return True

        def _on_rollout_end(self) -> None:
            if cfg.checkpoint_every > 0 and self.num_timesteps // cfg.checkpoint_every > self.saves:
                self.saves = self.num_timesteps // cfg.checkpoint_every
                (run / "checkpoints").mkdir(exist_ok=True)
                self.model.save(run / "checkpoints" / "latest.zip")
                write("training")
            last = self.all[-cfg.window :]
            ret = float(np.mean([a[0] for a in last])) if last else float("nan")
            dist = float(np.mean([a[1] for a in last])) if last else float("nan")
            crash = float(np.mean([a[2] for a in last])) if last else float("nan")
            wall, cpu = round(time.time() - t0, 2), round(time.process_time() - c0, 2)
            self.w.writerow([self.num_timesteps, wall, cpu, env.level, ret, dist, crash])
            self.f.flush()
            if show_progress:
                print(f"{self.num_timesteps:>9,d} level {env.level:.1f} return {ret:8.1f} dist {dist:5.2f} m "
                      f"crash {crash:4.2f} wall {time.time() - t0:6.0f} s", flush=True)  # fmt: skip
            w = self.eps[-cfg.window :]
            if env.level < 1.0 and len(w) >= cfg.window:
                d = float(np.mean([a[0] for a in w]))
                cr = float(np.mean([a[1] for a in w]))
                if d < cfg.advance_distance_m and cr < cfg.advance_crash_rate:
                    env.level = min(1.0, round(env.level + cfg.level_step, 6))
                    meta["history"].append([int(self.num_timesteps), env.level, d, cr])
                    self.eps.clear()
                    write("training")

        def _on_training_end(self) -> None:
            self.f.close()

    write("training")
    model.learn(cfg.timesteps, callback=Curriculum())
    model.save(run / "final_model.zip")
    meta["steps_per_s"] = int(model.num_timesteps) / (time.time() - t0)
    write("finished")
    return run / "final_model.zip"


def track_config(**kw) -> TrackTrainConfig:
    return replace(TrackTrainConfig(), **kw)
