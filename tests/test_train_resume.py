"""train(): the curriculum advancing end to end, checkpoints at every stage, and resume continuing the
run it resumes (curriculum, airframe, network) from every checkpoint."""

import csv
import hashlib
import json

import pytest

from st3m.cli.main import main
from st3m.sim.params import DEFAULT_VEHICLE

pytest.importorskip("stable_baselines3")

pytestmark = pytest.mark.slow  # training runs

# a threshold every episode crosses: k rises as soon as a window of episodes started at k is full
ALWAYS = {"threshold_fraction": -100.0, "window": 4, "k_max": 2, "max_steps": 100, "n_envs": 8, "n_steps": 64}


def _json(path):
    return json.loads(path.read_text())


def _first_k(run):
    """The k of the run's first rollout (progress.csv)."""
    rows = list(csv.DictReader((run / "progress.csv").open()))
    return int(rows[0]["k"])


def _heavy(tmp_path):
    f = tmp_path / "heavy.toml"
    f.write_text(DEFAULT_VEHICLE.read_text().replace("mass_kg = 1.0 ", "mass_kg = 1.3 "))
    return f


def test_the_curriculum_advances_to_K_with_a_checkpoint_at_every_stage(tmp_path, made_envs):
    from st3m.train.run import quick_config, train

    run = tmp_path / "run"
    train(quick_config(timesteps=4096, checkpoint_every=1024, seed=1, **ALWAYS), run, show_progress=False)
    meta = _json(run / "config.json")
    cur = meta["curriculum"]
    ks = [k for _, k in cur["history"]]
    assert cur["k"] == 2 and ks == [1, 2] and meta["status"] == "finished"
    env = made_envs[0]
    assert env.k == 2.0 and env.cruise_enabled  # the env followed the curriculum to K
    ck = run / "checkpoints"
    for passed, (t, k) in enumerate(cur["history"]):  # k_XX: the model that passed XX, sidecar at XX + 1
        side = _json(ck / f"k_{passed:02d}.json")
        assert (ck / f"k_{passed:02d}.zip").is_file()
        assert side["curriculum"]["k"] == k == passed + 1 and side["timesteps"] == t
        assert side["curriculum"]["history"] == cur["history"][: passed + 1]
    assert not (ck / "k_02.zip").exists()  # K is never passed
    latest = _json(ck / "latest.json")  # also saved while at K
    assert latest["timesteps"] == 4096 and latest["curriculum"]["k"] == 2
    final = _json(run / "final_model.json")
    assert final["curriculum"] == cur and final["timesteps"] == meta["timesteps_done"]

    # resumed from each, the run continues at the k its checkpoint holds
    for name, start_k in (("k_00", 1), ("k_01", 2), ("latest", 2)):
        out = tmp_path / f"from_{name}"
        assert main(["train", "--timesteps", "1024", "--out", str(out), "--quiet", "--n-envs", "8",
                     "--resume", str(ck / f"{name}.zip")]) == 0  # fmt: skip
        assert _first_k(out) == start_k, name
        got = _json(out / "config.json")
        assert (
            got["config"]["k_max"] == 2 and got["curriculum"]["history"][:start_k] == cur["history"][:start_k]
        )
        assert got["timesteps_done"] == _json(ck / f"{name}.json")["timesteps"] + 1024
    out = tmp_path / "from_final"
    assert main(["train", "--timesteps", "512", "--out", str(out), "--quiet", "--n-envs", "8",
                 "--resume", str(run / "final_model.zip")]) == 0  # fmt: skip
    assert _first_k(out) == 2 and _json(out / "config.json")["curriculum"]["history"] == cur["history"]


def test_a_direct_run_and_the_stage_at_K_write_periodic_checkpoints(tmp_path):
    from st3m.train.run import quick_config, train

    run = tmp_path / "run"
    train(quick_config(timesteps=2560, n_envs=8, direct=True, k_max=2, checkpoint_every=1024), run,
          show_progress=False)  # fmt: skip
    side = _json(run / "checkpoints" / "latest.json")
    assert side["curriculum"]["k"] == 2 and side["timesteps"] == 2048  # saved at 1,024 and 2,048
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == ["latest.json", "latest.zip"]


def test_ctrl_c_saves_a_checkpoint_and_the_run_config_before_going_on(tmp_path):
    from st3m.train.run import quick_config, train

    def interrupt(model, steps):
        raise KeyboardInterrupt

    run = tmp_path / "run"
    cfg = quick_config(timesteps=8192, checkpoint_every=0, seed=2, **ALWAYS)
    with pytest.raises(KeyboardInterrupt):
        train(cfg, run, show_progress=False, check=interrupt, check_every=2048)
    side = _json(run / "checkpoints" / "latest.json")
    meta = _json(run / "config.json")
    assert side["timesteps"] == 2048 and meta["status"] == "interrupted" and meta["timesteps_done"] == 2048
    assert side["curriculum"] == meta["curriculum"] and meta["curriculum"]["k"] >= 1
    out = tmp_path / "resumed"
    assert main(["train", "--timesteps", "512", "--out", str(out), "--quiet", "--n-envs", "8",
                 "--resume", str(run / "checkpoints" / "latest.zip")]) == 0  # fmt: skip
    assert _first_k(out) == side["curriculum"]["k"]


def test_the_run_config_holds_the_curriculum_while_a_resumed_run_trains(tmp_path):
    # before, a resume into the run's folder rewrote config.json without its curriculum; when that run
    # failed, resuming final_model.zip again restarted at k = 0
    from st3m.train.run import quick_config, train

    run = tmp_path / "run"
    train(quick_config(timesteps=1024, seed=3, **{**ALWAYS, "k_max": 1}), run, show_progress=False)
    assert _json(run / "config.json")["curriculum"]["k"] == 1

    def fail(model, steps):
        raise RuntimeError("power cut")

    cfg = quick_config(timesteps=4096, seed=3, **{**ALWAYS, "k_max": 1})
    with pytest.raises(RuntimeError):
        train(cfg, run, resume=run / "final_model.zip", show_progress=False, check=fail, check_every=512)
    meta = _json(run / "config.json")
    assert meta.get("curriculum", {}).get("k") == 1 and meta["status"] == "training"
    (run / "final_model.json").unlink()  # as in a run older than the sidecar: the run config is read
    out = tmp_path / "again"
    assert main(["train", "--timesteps", "512", "--out", str(out), "--quiet", "--n-envs", "8",
                 "--resume", str(run / "final_model.zip")]) == 0  # fmt: skip
    assert _first_k(out) == 1


def test_a_resume_into_the_same_folder_gives_an_older_final_model_its_sidecar(tmp_path):
    # a final_model.zip from before the sidecars keeps its curriculum (k = 2) once config.json says
    # where the resumed run is (k = 1)
    from st3m.train.run import quick_config, train

    run = tmp_path / "run"
    cfg = quick_config(timesteps=4096, seed=1, **ALWAYS)
    train(cfg, run, show_progress=False)
    assert _json(run / "config.json")["curriculum"]["k"] == 2
    (run / "final_model.json").unlink()

    def fail(model, steps):
        raise RuntimeError("power cut")

    with pytest.raises(RuntimeError):  # fails in its first rollout, at k = 1
        train(
            cfg, run, resume=run / "checkpoints" / "k_00.zip", show_progress=False, check=fail, check_every=1
        )
    assert _json(run / "config.json")["curriculum"]["k"] == 1
    assert _json(run / "final_model.json")["curriculum"]["k"] == 2
    out = tmp_path / "again"
    assert main(["train", "--timesteps", "512", "--out", str(out), "--quiet", "--n-envs", "8",
                 "--resume", str(run / "final_model.zip")]) == 0  # fmt: skip
    assert _first_k(out) == 2


def test_resume_in_place_with_the_runs_own_vehicle_file(tmp_path):
    # before: shutil.SameFileError, copying vehicle.toml onto itself
    run = tmp_path / "run"
    args = ["train", "--timesteps", "512", "--n-envs", "8", "--out", str(run), "--quiet"]
    assert main(args) == 0
    before = (run / "vehicle.toml").read_bytes()
    assert (
        main([*args, "--vehicle", str(run / "vehicle.toml"), "--resume", str(run / "final_model.zip")]) == 0
    )
    assert (run / "vehicle.toml").read_bytes() == before
    assert _json(run / "config.json")["timesteps_done"] == 1024


def test_resume_trains_on_the_runs_airframe_and_refuses_another(tmp_path, made_envs, capsys):
    heavy = _heavy(tmp_path)
    sha = hashlib.sha256(heavy.read_bytes()).hexdigest()
    run = tmp_path / "run"
    base = ["train", "--timesteps", "512", "--n-envs", "8", "--quiet"]
    assert main([*base, "--out", str(run), "--vehicle", str(heavy)]) == 0
    ckpt = str(run / "final_model.zip")
    # without --vehicle: the run's own vehicle.toml, not the default airframe
    assert main([*base, "--out", str(tmp_path / "a"), "--resume", ckpt]) == 0
    assert made_envs[-1].task.vehicle.mass.mass_kg == 1.3
    assert _json(tmp_path / "a" / "config.json")["vehicle_sha256"] == sha
    # another airframe is refused before anything is written ...
    assert (
        main([*base, "--out", str(tmp_path / "b"), "--resume", ckpt, "--vehicle", str(DEFAULT_VEHICLE)]) == 2
    )
    assert "another airframe" in capsys.readouterr().err and not (tmp_path / "b").exists()
    # ... unless asked for, into a new run folder
    other = [*base, "--resume", ckpt, "--vehicle", str(DEFAULT_VEHICLE), "--other-vehicle"]
    assert main([*other, "--out", str(run)]) == 2 and "new --out" in capsys.readouterr().err
    assert hashlib.sha256((run / "vehicle.toml").read_bytes()).hexdigest() == sha
    assert main([*other, "--out", str(tmp_path / "c")]) == 0
    assert made_envs[-1].task.vehicle.mass.mass_kg == 1.0
    assert _json(tmp_path / "c" / "config.json")["vehicle_name"] == "st3m-paper-trirotor"


def test_resume_keeps_the_curriculums_K_and_refuses_contradicting_flags(tmp_path, capsys):
    run = tmp_path / "run"
    base = ["train", "--timesteps", "512", "--n-envs", "8", "--quiet"]
    assert main([*base, "--out", str(run), "--k-max", "3"]) == 0  # a curriculum at k = 0 of K = 3
    ckpt = str(run / "final_model.zip")
    assert main([*base, "--out", str(tmp_path / "a"), "--resume", ckpt]) == 0  # K from the run: 3
    meta = _json(tmp_path / "a" / "config.json")
    assert meta["config"]["k_max"] == 3 and meta["curriculum"]["k_max"] == 3
    for flags, words in ((["--k-max", "10"], "K = 3"), (["--direct"], "--direct")):
        assert main([*base, "--out", str(tmp_path / "b"), "--resume", ckpt, *flags]) == 2
        assert words in capsys.readouterr().err and not (tmp_path / "b").exists()
    assert main([*base, "--out", str(tmp_path / "c"), "--resume", ckpt, "--k-max", "3"]) == 0


def test_the_progress_bar_counts_the_steps_on_top_of_the_checkpoint(tmp_path, monkeypatch):
    import rich.progress as rp

    from st3m.train.run import quick_config, train

    bars = []
    stop = rp.Progress.stop

    def record(self):
        bars.extend((t.completed, t.total) for t in self.tasks)
        stop(self)

    monkeypatch.setattr(rp.Progress, "stop", record)
    cfg = quick_config(timesteps=1024, n_envs=8)
    train(cfg, tmp_path / "a", show_progress=True)
    train(cfg, tmp_path / "b", resume=tmp_path / "a" / "final_model.zip", show_progress=True)
    assert bars == [(1024, 1024), (2048, 2048)]
