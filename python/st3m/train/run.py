"""``st3m train``: PPO (stable-baselines3) on the batched HRM env with the progressive curriculum.

A run folder ``runs/NAME/`` holds:

* ``config.json`` - the :class:`TrainConfig`, run id, vehicle name/hash, st3m version, and the
  curriculum state the run is in (written when training starts, at every raise of k and every
  checkpoint, and at the end; ``status`` says training, interrupted or finished)
* ``vehicle.toml`` - the exact vehicle file used
* ``tb/`` - TensorBoard logs (return, episode length, k, tracking distance, crash rate)
* ``checkpoints/k_XX.zip`` + ``k_XX.json`` - the model at the moment it passed level k = XX; the
  sidecar's curriculum is already at k = XX + 1, so resuming ``k_XX.zip`` trains at k = XX + 1
  (``k_09.zip`` holds the model that raised k to 10 = K). A curriculum to K writes k_00 .. k_{K-1}
* ``checkpoints/latest.zip`` + ``latest.json`` - the newest periodic checkpoint (every
  ``checkpoint_every`` steps, at every k, ``--direct`` runs too) or the one saved on Ctrl-C
* ``progress.csv`` - timesteps, wall time, k, mean return, mean distance per rollout (Fig. 6)
* ``final_model.zip`` + ``final_model.json`` - the trained policy (export it with ``st3m export``)
  and its curriculum state

Every ``.zip`` resumes with ``st3m train --resume`` (see :mod:`st3m.train.resume`).

There is no ``VecNormalize``: the observation is already scaled (so there are
no normalisation statistics to ship). Same seed, same result on the same
machine (single-threaded torch, seeded env and PPO).
"""

from __future__ import annotations

import csv
import json
import os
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
from st3m.train.resume import RESUMED_FIELDS, check_resume, resume_curriculum, resume_settings

__all__ = ["TrainConfig", "train", "resume_settings", "resume_curriculum", "RESUMED_FIELDS"]


@dataclass(frozen=True)
class TrainConfig:
    vehicle: str = str(DEFAULT_VEHICLE)
    k_max: int = 10  # K, metres
    direct: bool = False  # train at k = K from the start (paper Fig. 6 comparison)
    timesteps: int = 12_000_000  # steps to train (resumed: on top of the checkpoint's)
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
    checkpoint_every: int = 1_000_000  # steps between checkpoints/latest.zip saves (0: none)

    @property
    def threshold(self) -> float:
        return default_threshold(self.max_steps, self.threshold_fraction)


def _linear_schedule(start: float, end: float):
    """SB3 schedule: ``start`` at the beginning of ``learn``, ``end`` at its last update."""

    def rate(progress_remaining: float) -> float:
        return end + (start - end) * progress_remaining

    return rate


def _write_json(path: Path, data: dict) -> None:
    """Write ``data`` to ``path`` whole or not at all (an interrupt never leaves half a file)."""
    part = path.with_name(path.name + ".part")
    part.write_text(json.dumps(data, indent=2))
    os.replace(part, path)


def _save_checkpoint(model: Any, path: Path, curriculum: Curriculum) -> None:
    """``path`` (a .zip) and its ``.json`` sidecar: the curriculum state and the step count."""
    path.parent.mkdir(parents=True, exist_ok=True)
    part = path.with_name(path.stem + ".part.zip")
    model.save(part)
    os.replace(part, path)
    _write_json(path.with_suffix(".json"),
                {"curriculum": curriculum.state_dict(), "timesteps": int(model.num_timesteps)})  # fmt: skip


def _make_callback(cfg: TrainConfig, run_dir: Path, curriculum: Curriculum, show_progress: bool,
                   check: Callable[[Any, int], bool] | None = None, check_every: int = 0,
                   record: Callable[[str], None] | None = None):  # fmt: skip
    from stable_baselines3.common.callbacks import BaseCallback

    class CurriculumCallback(BaseCallback):
        """Raises k on the env, checkpoints, logs, draws the progress bar; ``record(status)`` writes
        the run's config.json with the curriculum's state."""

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
            self.next_save = 0
            self.closed = False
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
            if cfg.checkpoint_every > 0:
                self.next_save = (self.num_timesteps // cfg.checkpoint_every + 1) * cfg.checkpoint_every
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
                self.task_id = self.progress.add_task(  # a resumed run trains timesteps on top of its own
                    "train", total=self.num_timesteps + cfg.timesteps, completed=self.num_timesteps,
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
            saved = False
            if curriculum.maybe_advance(self.num_timesteps):
                _save_checkpoint(self.model, run_dir / "checkpoints" / f"k_{passed:02d}.zip", curriculum)
                self.training_env.k = float(curriculum.k)
                self.training_env.cruise_enabled = self._cruise_on()
                saved = True
            if cfg.checkpoint_every > 0 and self.num_timesteps >= self.next_save:
                _save_checkpoint(self.model, run_dir / "checkpoints" / "latest.zip", curriculum)
                while self.next_save <= self.num_timesteps:
                    self.next_save += cfg.checkpoint_every
                saved = True
            if saved and record is not None:
                record("training")
            if self.progress is not None:
                self.progress.update(self.task_id, completed=self.num_timesteps, k=curriculum.k,
                                     ret=f"{mean_ret:,.0f}")  # fmt: skip
            if check is not None and check_every > 0 and self.num_timesteps >= self.next_check:
                self.next_check += check_every
                self.stop = bool(check(self.model, self.num_timesteps))

        def _on_training_end(self) -> None:
            self.close()

        def close(self) -> None:
            if self.closed:
                return
            self.closed = True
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
    other_vehicle: bool = False,
) -> Path:
    """Train a policy into run folder ``out``; returns the path of ``final_model.zip``.

    ``resume``: a checkpoint to continue, as it was trained (:mod:`st3m.train.resume`: its curriculum,
    network kernel and airframe; ``other_vehicle`` allows fine-tuning it on another vehicle file);
    ``cfg.timesteps`` are then trained on top of the checkpoint's steps. Ctrl-C saves
    ``checkpoints/latest.zip`` before the KeyboardInterrupt goes on.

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
    if cfg.checkpoint_every < 0:
        raise St3mError(f"checkpoint_every must be >= 0 steps (0: no periodic checkpoint), "
                        f"got {cfg.checkpoint_every}")  # fmt: skip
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
        state = check_resume(cfg, resume, vehicle.sha256, run_dir, other_vehicle)
        if state is not None:  # the recorded curriculum goes on, with its own window and threshold
            curriculum = state
            cfg = replace(cfg, window=state.window)
    run_dir.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.torch_threads)

    old = _read_run_config(run_dir)
    meta = {"run_id": old.get("run_id") or uuid.uuid4().hex[:12], "st3m_version": __version__,
            "vehicle_name": vehicle.name, "vehicle_file": str(Path(cfg.vehicle).resolve()),
            "vehicle_sha256": vehicle.sha256, "config": asdict(cfg),
            "threshold": curriculum.threshold}  # fmt: skip
    task = TaskConfig(max_steps=cfg.max_steps, cruise_max_steps=cfg.cruise_max_steps, randomize=cfg.randomize)
    env = HoverVecEnv(vehicle, cfg.n_envs, task, seed=cfg.seed, reward_scale=cfg.reward_scale)
    env.seed(cfg.seed)
    if resume is not None:
        model = PPO.load(resume, env=env, device="cpu", tensorboard_log=str(run_dir / "tb"))
        # PPO.load re-seeds torch and the env with the seed saved in the checkpoint: use this run's
        model.seed = cfg.seed
        model.set_random_seed(cfg.seed)
        env.seed(cfg.seed)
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

    def record(status: str) -> None:
        meta.update({"status": status, "timesteps_done": int(model.num_timesteps),
                     "curriculum": curriculum.state_dict()})  # fmt: skip
        _write_json(run_dir / "config.json", meta)

    _pair_final_model(run_dir, old)  # before config.json, which paired an older final model, changes
    record("training")
    copy = run_dir / "vehicle.toml"
    if not (copy.is_file() and os.path.samefile(cfg.vehicle, copy)):  # resumed in place: it is the copy
        shutil.copyfile(cfg.vehicle, copy)
    cb = _make_callback(cfg, run_dir, curriculum, show_progress, check, check_every, record)
    start = int(model.num_timesteps)  # > 0 when resuming
    t0 = time.time()
    try:
        model.learn(cfg.timesteps, callback=cb, reset_num_timesteps=reset, tb_log_name="ppo")
    except KeyboardInterrupt:
        cb.close()
        _save_checkpoint(model, run_dir / "checkpoints" / "latest.zip", curriculum)
        record("interrupted")
        raise
    finally:
        cb.close()
    wall = time.time() - t0
    final = run_dir / "final_model.zip"
    _save_checkpoint(model, final, curriculum)
    meta.update({"wall_s": wall, "steps_per_s": (model.num_timesteps - start) / wall})
    record("finished")
    return final


def _read_run_config(run_dir: Path) -> dict:
    """The run folder's config.json as it was, or {} (none yet, or unreadable: it is rewritten)."""
    try:
        old = json.loads((run_dir / "config.json").read_text())
    except (OSError, ValueError):
        return {}
    return old if isinstance(old, dict) else {}


def _pair_final_model(run_dir: Path, old: dict) -> None:
    """Give a ``final_model.zip`` older than the sidecars its ``final_model.json``, from the config.json
    written with it, so resuming it still finds its curriculum once this run rewrites config.json."""
    final, side = run_dir / "final_model.zip", run_dir / "final_model.json"
    if final.is_file() and not side.is_file() and isinstance(old.get("curriculum"), dict):
        _write_json(side, {"curriculum": old["curriculum"], "timesteps": old.get("timesteps_done")})


def quick_config(**kw) -> TrainConfig:
    """A TrainConfig with overrides (used by the CLI and tests)."""
    return replace(TrainConfig(), **kw)
