"""``st3m train``: PPO (stable-baselines3) on the batched HRM env with the progressive curriculum.

A run folder ``runs/NAME/`` holds:

* ``config.json`` - the :class:`TrainConfig`, run id, vehicle name/hash, st3m version
* ``vehicle.toml`` - the exact vehicle file used
* ``tb/`` - TensorBoard logs (return, episode length, k, tracking distance, crash rate)
* ``checkpoints/k_XX.zip`` + ``k_XX.json`` - the model the moment level k = XX was passed
  (and the curriculum state), to resume from
* ``progress.csv`` - timesteps, wall time, k, mean return, mean distance per rollout (Fig. 6)
* ``final_model.zip`` - the trained policy (export it with ``st3m export``)

There is no ``VecNormalize``: the observation is already scaled (so there are
no normalisation statistics to ship). Same seed, same result on the same
machine (single-threaded torch, seeded env and PPO).
"""

from __future__ import annotations

import csv
import json
import shutil
import time
import uuid
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from st3m import __version__
from st3m.envs.task import TaskConfig
from st3m.errors import St3mError
from st3m.sim.params import DEFAULT_VEHICLE, load_vehicle
from st3m.train.curriculum import Curriculum, default_threshold

__all__ = ["TrainConfig", "train", "resume_settings", "resume_curriculum", "RESUMED_FIELDS"]


@dataclass(frozen=True)
class TrainConfig:
    vehicle: str = str(DEFAULT_VEHICLE)
    k_max: int = 10  # K, metres
    direct: bool = False  # train at k = K from the start (paper Fig. 6 comparison)
    timesteps: int = 12_000_000
    seed: int = 0
    n_envs: int = 128
    n_steps: int = 64  # per env per rollout -> 8192 samples per update
    batch_size: int = 2048
    n_epochs: int = 10
    learning_rate: float = 5e-4  # at the start, decaying linearly to learning_rate_final
    learning_rate_final: float = 5e-5  # a small final step lets the policy settle on the target
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    max_steps: int = 1000  # T
    # steps of a cruise episode (k = K): 20 s, so the moving target holds its 4-16 m/s for 10-17 s; at T
    # (10 s) it does so for a few seconds at most. Runs holding tune-cruise's 12 m/s: 2 of 3 (seeds 0-2)
    # at 20 s, none of 8 at 10 s with reward scale 0.1 (export/README.md)
    cruise_max_steps: int = 2000
    threshold_fraction: float = 0.65
    window: int = 100
    randomize: bool = True
    torch_threads: int = 1
    # PPO learns from reward * reward_scale (the logged returns and the curriculum stay unscaled): the
    # critic's targets shrink from ~300 to ~30, and hover is learnt in 1.0-1.2 M steps, not 2.5-3 M
    # (`st3m bench train`; reward_scale 0.02: 1.5 M, 0.2: 1.0 M). The shipped policy was trained at 1.0
    # with torch's tanh and 10 s cruise episodes (export/README.md).
    reward_scale: float = 0.1
    tanh_kernel: str = "sigmoid"  # how the hidden tanh is computed (st3m.train.policy); "torch" for nn.Tanh

    @property
    def threshold(self) -> float:
        return default_threshold(self.max_steps, self.threshold_fraction)


def _linear_schedule(start: float, end: float):
    """SB3 schedule: ``start`` at the beginning of ``learn``, ``end`` at its last update."""

    def rate(progress_remaining: float) -> float:
        return end + (start - end) * progress_remaining

    return rate


def _make_callback(cfg: TrainConfig, run_dir: Path, curriculum: Curriculum, show_progress: bool,
                   check: Callable[[Any, int], bool] | None = None, check_every: int = 0):  # fmt: skip
    from stable_baselines3.common.callbacks import BaseCallback

    class CurriculumCallback(BaseCallback):
        """Raises k on the env, checkpoints, logs, draws the progress bar."""

        def __init__(self) -> None:
            super().__init__()
            self.t0 = time.time()
            self.dist: list[float] = []
            self.crash: list[bool] = []
            self.rets: list[float] = []
            self.progress = None
            self.next_check = check_every
            self.stop = False
            self.task_id = None
            self.csv = open(run_dir / "progress.csv", "a", newline="")  # noqa: SIM115
            self.writer = csv.writer(self.csv)
            if self.csv.tell() == 0:
                self.writer.writerow(
                    ["timesteps", "wall_s", "k", "mean_return", "mean_distance", "crash_rate"]
                )

        @staticmethod
        def _cruise_on() -> bool:
            # the moving-target (cruise) episodes join at k = K; a hover-only run (K = 0) has none
            return curriculum.done and curriculum.k_max > 0

        def _on_training_start(self) -> None:
            self.training_env.k = float(curriculum.k)
            self.training_env.cruise_enabled = self._cruise_on()
            if show_progress:
                from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

                self.progress = Progress(
                    TextColumn("[bold]train"),
                    BarColumn(),
                    TextColumn("{task.completed:,.0f}/{task.total:,.0f}"),
                    TextColumn("k={task.fields[k]}/{task.fields[kmax]}"),
                    TextColumn("return {task.fields[ret]}"),
                    TimeElapsedColumn(),
                )
                self.progress.start()
                self.task_id = self.progress.add_task(
                    "train", total=cfg.timesteps, completed=self.num_timesteps,
                    k=curriculum.k, kmax=cfg.k_max, ret="-",
                )  # fmt: skip

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                ep = info.get("episode")
                if ep is not None:
                    curriculum.add_episode(ep["r"], info["k_start"])
                    self.rets.append(ep["r"])
                    self.dist.append(info["mean_distance"])
                    self.crash.append(info["crashed"])
            return not self.stop

        def _on_rollout_end(self) -> None:
            mean_ret = float(np.mean(self.rets[-cfg.window :])) if self.rets else float("nan")
            mean_d = float(np.mean(self.dist[-cfg.window :])) if self.dist else float("nan")
            crash = float(np.mean(self.crash[-cfg.window :])) if self.crash else float("nan")
            self.logger.record("curriculum/k", curriculum.k)
            self.logger.record("curriculum/threshold", curriculum.threshold)
            self.logger.record("track/mean_distance_m", mean_d)
            self.logger.record("track/crash_rate", crash)
            self.writer.writerow([self.num_timesteps, round(time.time() - self.t0, 3), curriculum.k,
                                  mean_ret, mean_d, crash])  # fmt: skip
            self.csv.flush()
            passed = curriculum.k
            if curriculum.maybe_advance(self.num_timesteps):
                ck = run_dir / "checkpoints"
                ck.mkdir(exist_ok=True)
                self.model.save(ck / f"k_{passed:02d}.zip")
                (ck / f"k_{passed:02d}.json").write_text(
                    json.dumps(
                        {"curriculum": curriculum.state_dict(), "timesteps": self.num_timesteps}, indent=2
                    )
                )
                self.training_env.k = float(curriculum.k)
                self.training_env.cruise_enabled = self._cruise_on()
            if self.progress is not None:
                self.progress.update(self.task_id, completed=self.num_timesteps, k=curriculum.k,
                                     ret=f"{mean_ret:,.0f}")  # fmt: skip
            if check is not None and check_every > 0 and self.num_timesteps >= self.next_check:
                self.next_check += check_every
                self.stop = bool(check(self.model, self.num_timesteps))

        def _on_training_end(self) -> None:
            if self.progress is not None:
                self.progress.stop()
            self.csv.close()

    return CurriculumCallback()


def train(
    cfg: TrainConfig,
    out: str | Path,
    resume: str | Path | None = None,
    show_progress: bool = True,
    check: Callable[[Any, int], bool] | None = None,
    check_every: int = 0,
) -> Path:
    """Train a policy into run folder ``out``; returns the path of ``final_model.zip``.

    ``check(model, timesteps)``, when given, is called after the first rollout past every
    ``check_every`` steps; training stops early when it returns True (``st3m bench train`` uses it to
    find when a hover policy first passes the acceptance). It must not touch the training env.
    """
    try:
        import torch
        from stable_baselines3 import PPO
    except ImportError as exc:  # pragma: no cover
        raise St3mError("training needs the [train] extra: pip install -e '.[train]'") from exc

    from st3m.envs.vec import HoverVecEnv
    from st3m.train.policy import policy_kwargs

    if not (np.isfinite(cfg.reward_scale) and cfg.reward_scale > 0):
        raise St3mError(f"reward_scale must be a finite number > 0, got {cfg.reward_scale!r}")
    policy_kwargs(cfg.tanh_kernel)  # refuses an unknown kernel before anything is written
    if cfg.cruise_max_steps < 1 or cfg.max_steps < 1:
        raise St3mError(f"episode lengths must be >= 1 step, got max_steps={cfg.max_steps}, "
                        f"cruise_max_steps={cfg.cruise_max_steps}")  # fmt: skip
    vehicle = load_vehicle(cfg.vehicle)
    run_dir = Path(out)
    if run_dir.exists() and (run_dir / "final_model.zip").exists() and resume is None:
        raise St3mError(f"{run_dir} already holds a trained model; choose another --out or pass --resume")
    curriculum = Curriculum(k_max=cfg.k_max, threshold=cfg.threshold, window=cfg.window,
                            k=cfg.k_max if cfg.direct else 0)  # fmt: skip
    if resume is not None:  # checked before anything is written
        resume = Path(resume)
        if not resume.is_file():
            raise St3mError(f"checkpoint {resume} not found (look in runs/NAME/checkpoints/)")
        curriculum = resume_curriculum(resume) or curriculum
    run_dir.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.torch_threads)

    run_id = uuid.uuid4().hex[:12]
    meta = {"run_id": run_id, "st3m_version": __version__, "vehicle_name": vehicle.name,
            "vehicle_file": str(Path(cfg.vehicle).resolve()), "vehicle_sha256": vehicle.sha256,
            "config": asdict(cfg), "threshold": cfg.threshold}  # fmt: skip
    task = TaskConfig(max_steps=cfg.max_steps, cruise_max_steps=cfg.cruise_max_steps, randomize=cfg.randomize)
    env = HoverVecEnv(vehicle, cfg.n_envs, task, seed=cfg.seed, reward_scale=cfg.reward_scale)
    env.seed(cfg.seed)
    if resume is not None:
        model = PPO.load(resume, env=env, device="cpu", tensorboard_log=str(run_dir / "tb"))
        # PPO.load re-seeds torch and the env with the seed saved in the checkpoint: use this run's
        model.seed = cfg.seed
        model.set_random_seed(cfg.seed)
        env.seed(cfg.seed)
        old = run_dir / "config.json"
        if old.is_file():
            meta["run_id"] = json.loads(old.read_text()).get("run_id", run_id)
        meta["resumed_from"] = str(resume)
        reset = False
    else:
        model = PPO(
            "MlpPolicy", env, n_steps=cfg.n_steps, n_epochs=cfg.n_epochs,
            batch_size=min(cfg.batch_size, cfg.n_steps * cfg.n_envs),  # small runs: one minibatch
            learning_rate=_linear_schedule(cfg.learning_rate, cfg.learning_rate_final),
            gamma=cfg.gamma, gae_lambda=cfg.gae_lambda,
            clip_range=cfg.clip_range, ent_coef=cfg.ent_coef, policy_kwargs=policy_kwargs(cfg.tanh_kernel),
            seed=cfg.seed, device="cpu", verbose=0, tensorboard_log=str(run_dir / "tb"),
        )  # fmt: skip
        reset = True
    (run_dir / "config.json").write_text(json.dumps(meta, indent=2))
    shutil.copyfile(cfg.vehicle, run_dir / "vehicle.toml")
    cb = _make_callback(cfg, run_dir, curriculum, show_progress, check, check_every)
    start = int(model.num_timesteps)  # > 0 when resuming
    t0 = time.time()
    model.learn(cfg.timesteps, callback=cb, reset_num_timesteps=reset, tb_log_name="ppo")
    wall = time.time() - t0
    final = run_dir / "final_model.zip"
    model.save(final)
    meta.update(
        {
            "wall_s": wall,
            "timesteps_done": int(model.num_timesteps),
            "steps_per_s": (model.num_timesteps - start) / wall,
            "curriculum": curriculum.state_dict(),
        }
    )
    (run_dir / "config.json").write_text(json.dumps(meta, indent=2))
    return final


# The settings a resumed run keeps from the run it continues unless told otherwise (they change what PPO
# learns from or how the network computes), and the values runs made before each field existed trained with.
RESUMED_FIELDS = {"reward_scale": 1.0, "tanh_kernel": "torch", "cruise_max_steps": 1000}


def resume_settings(checkpoint: str | Path) -> dict[str, Any]:
    """The :data:`RESUMED_FIELDS` of the run that wrote ``checkpoint`` (its ``config.json``, found beside
    ``final_model.zip`` or one folder above ``checkpoints/k_XX.zip``); {} when no run config is found.

    A run config that predates a field gives that field's old value (runs before the reward scale
    trained at 1.0 with torch's tanh and 10 s cruise episodes), so resuming one continues it as it was.
    """
    ck = Path(checkpoint)
    for folder in (ck.parent, ck.parent.parent):
        f = folder / "config.json"
        if f.is_file():
            try:
                saved = json.loads(f.read_text())["config"]
                if not isinstance(saved, dict):
                    raise TypeError("its 'config' is not a table")
            except (ValueError, KeyError, TypeError) as exc:
                raise St3mError(f"{f} is not an st3m run config ({exc}); pass --reward-scale, --tanh-kernel "
                                "and --cruise-max-steps explicitly, or remove it") from exc  # fmt: skip
            return {k: saved.get(k, old) for k, old in RESUMED_FIELDS.items()}
    return {}


def resume_curriculum(checkpoint: str | Path) -> Curriculum | None:
    """The curriculum to resume ``checkpoint`` with: its sidecar ``k_XX.json``, else, for a
    ``final_model.zip``, the state its run's ``config.json`` recorded at the end; None when neither
    exists (the curriculum then starts again at k = 0, or at K with ``direct``). An unreadable one is
    refused: resuming must not silently restart a finished curriculum."""
    ck = Path(checkpoint)
    sources = ((ck.with_suffix(".json"), "checkpoint sidecar"), (ck.parent / "config.json", "run config"))
    for f, where in sources:
        if not f.is_file():
            continue
        try:
            state = json.loads(f.read_text()).get("curriculum")
            if state is None and where == "run config":
                return None  # the run had not finished: its config holds no curriculum yet
            if not isinstance(state, dict):
                raise TypeError("its 'curriculum' is not a table")
            return Curriculum.from_state_dict(state)
        except (ValueError, TypeError, AttributeError, KeyError) as exc:
            raise St3mError(f"{f} ({where}) holds no readable curriculum state ({exc}); repair or remove it "
                            "(the curriculum then restarts at k = 0, or at k = K with --direct), or resume "
                            "from another checkpoint in the run's checkpoints/ folder") from exc  # fmt: skip
    return None


def quick_config(**kw) -> TrainConfig:
    """A TrainConfig with overrides (used by the CLI and tests)."""
    return replace(TrainConfig(), **kw)
