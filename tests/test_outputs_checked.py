"""Outputs are checked before the work: one-line errors, nothing half-written, nothing replaced silently.

`st3m export --out`, `st3m firmware-config --out`, `st3m train --out` and `st3m demo --out` on a path that
cannot be a folder (an ancestor is a file: root ignores permission bits, a file in the way stops
everyone); `st3m export` writing policy.onnx and st3m_policy.h both or neither, and refusing to replace
them without --force.
"""

from __future__ import annotations

import json
import shutil

import pytest

from st3m.cli.main import main
from st3m.errors import St3mError
from st3m.paths import check_output_dir, check_output_path
from st3m.sim.params import DEFAULT_VEHICLE, load_vehicle


def _no_work(*a, **k):
    raise AssertionError("the work started although its output path was bad")


@pytest.fixture
def blocker(tmp_path):
    f = tmp_path / "afile"
    f.write_text("a file where a folder should be")
    return f


# ---------------------------------------------------------------- the checks themselves
def test_check_output_dir_without_create_leaves_nothing(tmp_path, blocker):
    d = tmp_path / "new" / "run"
    assert check_output_dir(d, "run folder", create=False) == d
    assert not (tmp_path / "new").exists()
    with pytest.raises(St3mError, match=r"afile is a file, not a folder"):
        check_output_dir(blocker / "run", "run folder", create=False)
    with pytest.raises(St3mError, match=r"is a file, not a folder"):
        check_output_dir(blocker, "run folder")
    with pytest.raises(St3mError, match=r"afile is a file, not a folder"):
        check_output_dir(blocker / "a" / "b", "export folder")


def test_check_output_path_overwrite(tmp_path):
    p = tmp_path / "x.jsonl"
    p.write_text("old")
    assert check_output_path(p, "log") == p  # default: replacing is allowed
    with pytest.raises(St3mError, match=r"already exists; pass --force to replace it"):
        check_output_path(p, "log", overwrite=False)
    assert p.read_text() == "old"


# ---------------------------------------------------------------- each command, before its work
def test_firmware_config_out_under_a_file(blocker, monkeypatch, capsys):
    monkeypatch.setattr("st3m.firmware.config_header.write_header", _no_work)
    assert main(["firmware-config", "--out", str(blocker / "x.h")]) == 2
    err = capsys.readouterr().err
    assert "afile is a file, not a folder" in err and "Traceback" not in err


def test_firmware_config_out_is_a_folder(tmp_path, capsys):
    assert main(["firmware-config", "--out", str(tmp_path)]) == 2
    assert "is a folder; give a file name in it" in capsys.readouterr().err


def test_train_out_under_a_file(blocker, monkeypatch, capsys):
    monkeypatch.setattr("st3m.train.run.train", _no_work)
    assert main(["train", "--timesteps", "10", "--out", str(blocker / "run")]) == 2
    assert "cannot create the run folder" in capsys.readouterr().err


def test_demo_out_under_a_file(blocker, monkeypatch, capsys):
    monkeypatch.setattr("st3m.link.session.fly_sim", _no_work)
    assert main(["demo", "--out", str(blocker / "demo")]) == 2
    assert "cannot create the demo folder" in capsys.readouterr().err


def test_export_out_under_a_file_fails_before_loading(blocker, monkeypatch, capsys):
    # before: the model was loaded and exported (about 5 s), then NotADirectoryError
    monkeypatch.setattr("st3m.export.weights.load_policy", _no_work)
    assert main(["export", "--onnx", "--c", "--model", "whatever", "--out", str(blocker / "x")]) == 2
    assert "cannot create the export folder" in capsys.readouterr().err


# ---------------------------------------------------------------- st3m export: a pair, never half
@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    sb3 = pytest.importorskip("stable_baselines3")
    pytest.importorskip("onnx")
    from st3m.envs.vec import HoverVecEnv
    from st3m.train.policy import policy_kwargs

    d = tmp_path_factory.mktemp("runs") / "r1"
    d.mkdir()
    m = sb3.PPO("MlpPolicy", HoverVecEnv(load_vehicle(), 2, seed=0), policy_kwargs=policy_kwargs(),
                seed=0, device="cpu")  # fmt: skip
    m.save(d / "final_model.zip")
    shutil.copy(DEFAULT_VEHICLE, d / "vehicle.toml")
    v = load_vehicle()
    cfg = {"run_id": "pair-test", "vehicle_file": str(DEFAULT_VEHICLE), "vehicle_sha256": v.sha256,
           "vehicle_name": v.name, "st3m_version": "0.1.0", "status": "finished",
           "curriculum": {"k": 10, "k_max": 10}}  # fmt: skip
    (d / "config.json").write_text(json.dumps(cfg))
    return d


def test_export_refuses_to_replace_without_force(run_dir, tmp_path, monkeypatch, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "policy.onnx").write_text("old onnx")
    monkeypatch.setattr("st3m.export.weights.load_policy", _no_work)
    assert main(["export", "--onnx", "--c", "--model", str(run_dir), "--out", str(out)]) == 2
    assert "policy.onnx already exists; pass --force" in capsys.readouterr().err
    assert (out / "policy.onnx").read_text() == "old onnx"


def test_export_help_says_force():
    from typer.testing import CliRunner

    from st3m.cli.main import app

    r = CliRunner().invoke(app, ["export", "--help"], env={"COLUMNS": "200"})
    assert "--force" in r.output and "unless --force" in r.output


def test_export_header_failure_leaves_the_old_pair(run_dir, tmp_path, monkeypatch, capsys):
    # before: a new policy.onnx was written, then the header failed, leaving it beside the old header
    out = tmp_path / "out"
    out.mkdir()
    (out / "policy.onnx").write_text("old onnx")
    (out / "st3m_policy.h").write_text("old header")

    def broken_header(*a, **k):
        raise St3mError("compiler exploded")

    monkeypatch.setattr("st3m.export.c_header.export_c", broken_header)
    rc = main(["export", "--onnx", "--c", "--force", "--model", str(run_dir), "--out", str(out)])
    assert rc == 2 and "compiler exploded" in capsys.readouterr().err
    assert (out / "policy.onnx").read_text() == "old onnx"
    assert (out / "st3m_policy.h").read_text() == "old header"
    assert sorted(p.name for p in out.iterdir()) == ["policy.onnx", "st3m_policy.h"]  # no temp left


@pytest.mark.slow
def test_export_force_replaces_both(run_dir, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "policy.onnx").write_text("old onnx")
    (out / "st3m_policy.h").write_text("old header")
    assert main(["export", "--onnx", "--c", "--force", "--model", str(run_dir), "--out", str(out),
                 "--json"]) == 0  # fmt: skip
    res = json.loads(capsys.readouterr().out)
    assert res["onnx"]["path"] == str(out / "policy.onnx") and res["c"]["path"] == str(out / "st3m_policy.h")
    assert (out / "policy.onnx").stat().st_size > 10_000
    assert "st3m_policy_forward" in (out / "st3m_policy.h").read_text()
    assert sorted(p.name for p in out.iterdir()) == ["policy.onnx", "st3m_policy.h"]


@pytest.mark.parametrize("option", ["--truth-log", "--pty-link"])
def test_sim_device_outputs_under_a_file(option, blocker, monkeypatch, capsys):
    monkeypatch.setattr("st3m.simdevice.SimDevice", _no_work)
    monkeypatch.setattr("st3m.simdevice.PtyPort", _no_work)
    assert main(["sim-device", "--duration", "1", option, str(blocker / "x")]) == 2
    err = capsys.readouterr().err
    assert "afile is a file, not a folder" in err and "Traceback" not in err
