"""Seed and hyperparameter sweeps of ``st3m train`` on Ray Tune (``st3m sweep``; the [sweep] extra).

Each trial is one training run (:func:`st3m.train.run.train`) with the TrainConfig of its point in
the :class:`~st3m.train.sweep_space.SweepSpace`. When it has trained, the trial exports its policy
(``policy.onnx`` in its run folder) and flies it on the ST3M tuning trajectories, scored exactly as
``st3m tune-planner`` scores a setting (:func:`st3m.eval.tuning.planner.score_on_tuning`: the
geometric mean of the ratios ST3M / PID of Table II's measures; lower is better, a crash on any
tuning trajectory disqualifies). The PID's measures, the denominators, are flown once per sweep.

While training, a trial reports to Tune every ``report_every`` steps (steps, curriculum k, mean
return, and with ``score_every`` the tuning score so far); its last report holds the final score.

Layout of ``OUT/NAME/`` (Tune's experiment folder):

* ``sweep.json`` - the space, the scoring settings and the PID reference (``--resume`` reads it)
* ``runs/<trial id>/`` - the trial's run folder, as ``st3m train`` writes it: ``tb/`` (TensorBoard),
  ``progress.csv``, ``checkpoints/``, ``final_model.zip``; and ``policy.onnx``, ``tuning_score.json``
* ``<Tune's trial folder>/`` - Tune's own record of each trial (``result.json``, ``progress.csv``)
* ``results.csv``, ``results.json`` - one row per trial, and the best one

Runs locally on every core (Ray starts and stops with the sweep) unless ``address`` names a running
Ray cluster (``"auto"`` or ``host:port``; OUT must then be storage every node can write). On a
cluster the trials run the driver's st3m package, shipped with the job (its dependencies must be
installed on the nodes); numba compiles it afresh there, minutes per new worker. After an
interrupt, :func:`run_sweep` with ``resume`` restores the experiment (Tune's restore): finished
trials are kept, and an unfinished one continues from its run's ``checkpoints/latest.zip``.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from st3m.errors import St3mError
from st3m.paths import check_output_dir
from st3m.train.sweep_space import SweepSpace

__all__ = ["SweepSettings", "run_sweep", "check_sweep", "best_row", "SWEEP_FILE", "RESULT_KEYS"]

SWEEP_FILE = "sweep.json"
# the columns of results.csv after the varied fields
RESULT_KEYS = ("score", "crashed", "timesteps", "k", "mean_return", "train_wall_s", "steps_per_s",
               "status", "trial_id", "run")  # fmt: skip


@dataclass(frozen=True)
class SweepSettings:
    """How a sweep runs and scores.

    Args:
        samples: draws of the random (or Optuna) part; each is run at every grid point.
        search: ``"random"`` (Tune's variant generator) or ``"optuna"`` (Optuna's TPE sampler, needs
            optuna; grids are not allowed with it).
        max_concurrent: trials at once (0: as many as the CPUs allow, ``cpus_per_trial`` each).
        cpus_per_trial: CPUs Tune reserves for a trial (a trial trains with ``torch_threads``).
        score_seeds: randomised vehicles per tuning flight (tune-planner's ``--seeds``, 5).
        score_seed: base seed of that randomisation (tune-planner's ``--seed``, 100).
        report_every: steps between a trial's reports to Tune while it trains.
        score_every: steps between tuning scores while it trains (0: only the final one).
    """

    samples: int = 1
    search: str = "random"
    max_concurrent: int = 0
    cpus_per_trial: float = 1.0
    score_seeds: int = 5
    score_seed: int = 100
    report_every: int = 100_000
    score_every: int = 0

    def check(self) -> None:
        if self.samples < 1:
            raise St3mError(f"--samples must be >= 1, got {self.samples}")
        if self.search not in ("random", "optuna"):
            raise St3mError(f"unknown search {self.search!r}; use random or optuna")
        if self.max_concurrent < 0 or not self.cpus_per_trial > 0:
            raise St3mError("--max-concurrent must be >= 0 and --cpus-per-trial > 0")
        if self.score_seeds < 1 or self.report_every < 1 or self.score_every < 0:
            raise St3mError("--score-seeds and --report-every must be >= 1, --score-every >= 0")


def _tune():
    try:
        from ray import tune
    except ImportError:
        raise St3mError("st3m sweep needs Ray Tune: pip install -e '.[train,sweep]'") from None
    return tune


def _param_space(space: SweepSpace, search: str) -> dict[str, Any]:
    tune = _tune()
    ps: dict[str, Any] = {n: tune.grid_search(v) for n, v in space.grid.items()}
    ps.update({n: tune.choice(v) for n, v in space.choice.items()})
    for n, (kind, lo, hi) in space.ranges.items():
        if isinstance(lo, int):
            ps[n] = (tune.randint if kind == "uniform" else tune.lograndint)(lo, hi + 1)
        else:
            ps[n] = (tune.uniform if kind == "uniform" else tune.loguniform)(lo, hi)
    return ps


def _latest_metrics(model) -> dict[str, float]:
    """Steps, curriculum k and mean return of the last 100 episodes, from a model in training."""
    import numpy as np

    rets = [ep["r"] for ep in model.ep_info_buffer] if model.ep_info_buffer else []
    return {"timesteps": int(model.num_timesteps), "k": float(model.get_env().k),
            "mean_return": float(np.mean(rets)) if rets else float("nan")}  # fmt: skip


def _last_mean_return(run_dir: Path) -> float:
    """The mean return of the run's last rollout (its progress.csv), NaN when it has none."""
    try:
        with open(run_dir / "progress.csv", newline="") as f:
            rows = list(csv.DictReader(f))
        return float(rows[-1]["mean_return"])
    except (OSError, IndexError, KeyError, ValueError):
        return float("nan")


def _score(ctrl, vehicle, ref: dict, st: SweepSettings) -> dict[str, Any]:
    from st3m.eval.tuning.planner import score_on_tuning

    r = score_on_tuning(ctrl, vehicle, ref, seeds=st.score_seeds, seed=st.score_seed)
    return {"score": r["score"], "crashed": int(r["crashed"]), "per_trajectory": r["per_trajectory"]}


def trial(
    config: dict[str, Any], *, base: dict[str, Any], ref: dict, settings: dict[str, Any], runs: str
) -> None:
    """One Tune trial: train ``base`` with ``config``'s fields into ``runs/<trial id>``, export and score
    it on the tuning trajectories (PID measures ``ref``), reporting to Tune as it goes."""
    import time

    from st3m.control.factory import make_controller
    from st3m.control.st3m_controller import ST3MController
    from st3m.export.onnx import export_onnx
    from st3m.export.weights import load_policy
    from st3m.sim.params import load_vehicle
    from st3m.train.run import TrainConfig, train

    tune = _tune()
    st = SweepSettings(**settings)
    cfg = replace(TrainConfig(**base), **config)
    vehicle = load_vehicle(cfg.vehicle)
    run_dir = Path(runs) / tune.get_context().get_trial_id()  # Tune keeps the trial id on a restore
    nan = {"score": float("nan")}
    scored_at = 0

    def check(model, steps: int) -> bool:
        nonlocal scored_at
        row = {**_latest_metrics(model), **nan}
        if st.score_every and steps - scored_at >= st.score_every:
            scored_at = steps
            row.update(_score(ST3MController.from_sb3(vehicle, model), vehicle, ref, st))
            row.pop("per_trajectory")
        tune.report(row)
        return False

    final = run_dir / "final_model.zip"
    t0 = time.time()
    if not final.is_file():  # a restored trial goes on from its latest checkpoint
        latest = run_dir / "checkpoints" / "latest.zip"
        resume, steps = None, cfg.timesteps
        if latest.is_file():
            done = json.loads(latest.with_suffix(".json").read_text()).get("timesteps", 0)
            resume, steps = latest, max(cfg.timesteps - int(done), 1)
        train(replace(cfg, timesteps=steps), run_dir, resume=resume, show_progress=False, check=check,
              check_every=st.report_every)  # fmt: skip
    meta = json.loads((run_dir / "config.json").read_text())
    pw, sb3 = load_policy(run_dir)
    onnx = export_onnx(sb3, run_dir, weights=pw)["path"]
    row = {"timesteps": int(meta["timesteps_done"]), "k": float(meta["curriculum"]["k"]),
           "mean_return": _last_mean_return(run_dir),
           "train_wall_s": float(meta.get("wall_s", time.time() - t0)),
           "steps_per_s": float(meta.get("steps_per_s", float("nan"))), "run": str(run_dir),
           "policy": str(onnx)}  # fmt: skip
    row.update(_score(make_controller("st3m", vehicle, policy=onnx), vehicle, ref, st))
    (run_dir / "tuning_score.json").write_text(json.dumps(row, indent=2))
    row.pop("per_trajectory")
    tune.report(row)


def _progress_callback(progress: Callable[[dict], None]):
    """A Tune callback that hands each trial's reports to ``progress(row)``. Tune pickles its
    callbacks into the experiment state; ``progress`` (a console, a closure) is left out of it."""
    tune = _tune()

    class Progress(tune.Callback):
        progress: Callable[[dict], None] | None = None

        def __getstate__(self) -> dict:
            return {"progress": None}

        def on_trial_result(self, iteration, trials, trial, result, **info):
            if self.progress is not None:
                keys = ("timesteps", "k", "mean_return", "score", "crashed")
                self.progress(
                    {"trial_id": trial.trial_id, **trial.config, **{k: result.get(k) for k in keys}}
                )

    cb = Progress()  # not through a closure: cloudpickle would pickle the class with its closures
    cb.progress = progress
    return cb


def _rows(results, varied: list[str]) -> list[dict[str, Any]]:
    rows = []
    for r in results:
        m = r.metrics or {}
        row = {n: (r.config or {}).get(n) for n in varied}
        row.update({k: m.get(k) for k in RESULT_KEYS})
        row["trial_id"] = m.get("trial_id") or Path(r.path).name
        row["status"] = "error" if r.error else ("finished" if m.get("policy") else "unfinished")
        if r.error:
            row["error"] = str(r.error).strip().splitlines()[-1][:300]
        rows.append(row)
    return rows


def best_row(rows: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The lowest score among the finished trials with no crash on the tuning trajectories (else among
    all finished ones), as ``st3m tune-planner`` chooses; None when none finished."""
    done = [r for r in rows if r["status"] == "finished" and r.get("score") is not None
            and math.isfinite(r["score"])]  # fmt: skip
    ok = [r for r in done if r["crashed"] == 0] or done
    return min(ok, key=lambda r: r["score"]) if ok else None


def _write_results(exp: Path, rows: list[dict], varied: list[str], summary: dict) -> None:
    cols = [*varied, *RESULT_KEYS]
    with open(exp / "results.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    (exp / "results.json").write_text(json.dumps({**summary, "trials": rows}, indent=2, default=str))


def _pid_reference(vehicle_file: str, st: SweepSettings) -> dict:
    from st3m.eval.tuning.planner import pid_reference
    from st3m.sim.params import load_vehicle

    return pid_reference(load_vehicle(vehicle_file), seeds=st.score_seeds, seed=st.score_seed)


def check_sweep(out: str | Path, name: str, space: SweepSpace | None, settings: SweepSettings):
    """Refuse (St3mError, one line) a new sweep that cannot run, before any flight or trial; returns
    the TrainConfig its trials start from."""
    if space is None:
        raise St3mError("a new sweep needs a space (--grid/--choice/--uniform/--seeds)")
    settings.check()
    if settings.search == "optuna":
        if space.grid:
            raise St3mError("--search optuna draws every value: use --choice, not --grid or --seeds")
        try:
            import optuna  # noqa: F401
        except ImportError:
            raise St3mError("--search optuna needs optuna: pip install optuna") from None
    _tune()
    exp = Path(out).resolve() / name
    if (exp / "tuner.pkl").exists() or (exp / SWEEP_FILE).exists():
        raise St3mError(f"{exp} already holds a sweep; pass --resume to finish it or use another --name")
    return space.check()


def run_sweep(
    out: str | Path,
    name: str,
    space: SweepSpace | None = None,
    settings: SweepSettings | None = None,
    *,
    address: str | None = None,
    resume: bool = False,
    progress: Callable[[dict], None] | None = None,
) -> dict[str, Any]:
    """Run (or with ``resume``, restore and finish) the sweep ``out/name``; see the module docstring.

    Returns ``{"experiment", "varied", "trials": [rows], "best": row or None, "settings", ...}`` and
    writes it as ``results.json`` (and the rows as ``results.csv``) in the experiment folder.
    """
    tune = _tune()
    import ray

    exp = Path(out).resolve() / name
    sweep_file = exp / SWEEP_FILE
    if resume:
        if not sweep_file.is_file():
            raise St3mError(f"no sweep to resume at {exp} (no {SWEEP_FILE}); start it without --resume")
        saved = json.loads(sweep_file.read_text())
        space = SweepSpace(**saved["space"])
        settings = SweepSettings(**saved["settings"])
        base, ref = saved["base"], saved["pid_reference"]
    else:
        settings = settings or SweepSettings()
        cfg = check_sweep(out, name, space, settings)
        base = asdict(replace(cfg, vehicle=str(Path(cfg.vehicle).resolve())))
        check_output_dir(exp, "sweep folder")
        ref = _pid_reference(base["vehicle"], settings)
        sweep_file.write_text(json.dumps({"space": asdict(space), "settings": asdict(settings), "base": base,
                                          "pid_reference": ref}, indent=2))  # fmt: skip

    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")
    started = not ray.is_initialized()
    if started:
        # on a cluster, the trials run this st3m (the package is shipped with the job; its
        # dependencies must be installed on the nodes)
        import st3m

        env = None if address is None else {"py_modules": [str(Path(st3m.__file__).parent)],
                                             "excludes": ["__pycache__"]}  # fmt: skip
        ray.init(address=address, include_dashboard=False, logging_level="ERROR", log_to_driver=False,
                 configure_logging=True, runtime_env=env)  # fmt: skip
    try:
        fn = tune.with_resources(
            tune.with_parameters(
                trial, base=base, ref=ref, settings=asdict(settings), runs=str(exp / "runs")
            ),
            {"cpu": settings.cpus_per_trial},
        )
        if resume:
            if not tune.Tuner.can_restore(str(exp)):
                raise St3mError(
                    f"Tune cannot restore {exp} (no tuner.pkl); start a new sweep with another --name"
                )
            tuner = tune.Tuner.restore(str(exp), fn, resume_unfinished=True, restart_errored=True)
            # the restored progress callback lost its printer in the pickle; Tune has no public way
            # to pass callbacks to a restore, so give it back (without: the trials run, unprinted)
            run_config = getattr(getattr(tuner, "_local_tuner", None), "get_run_config", lambda: None)()
            for cb in getattr(run_config, "callbacks", None) or []:
                if hasattr(cb, "progress"):
                    cb.progress = progress
        else:
            search_alg = None
            if settings.search == "optuna":
                from ray.tune.search.optuna import OptunaSearch

                search_alg = OptunaSearch(metric="score", mode="min", seed=base["seed"])
            tuner = tune.Tuner(
                fn,
                param_space=_param_space(space, settings.search),
                tune_config=tune.TuneConfig(num_samples=settings.samples, search_alg=search_alg,
                                            max_concurrent_trials=settings.max_concurrent or None),
                run_config=tune.RunConfig(name=name, storage_path=str(exp.parent), verbose=0,
                                          callbacks=[_progress_callback(progress)] if progress else None),
            )  # fmt: skip
        results = tuner.fit()
    finally:
        if started:
            ray.shutdown()
    varied = space.varied()
    rows = _rows(results, varied)
    # finished first, then those that flew the whole tuning set, each by score (tune-planner's rule)
    rows.sort(key=lambda r: (r["status"] != "finished", (r["crashed"] or 0) != 0,
                             r["score"] if r["score"] is not None else math.inf))  # fmt: skip
    summary = {"experiment": str(exp), "varied": varied, "best": best_row(rows),
               "settings": asdict(settings), "space": asdict(space)}  # fmt: skip
    _write_results(exp, rows, varied, summary)
    return {**summary, "trials": rows}
