"""Bad input to the exporters and to OnnxPolicy: clear St3mErrors, never a wrong file."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("onnx")

import gymnasium as gym  # noqa: E402
import onnx  # noqa: E402
import torch  # noqa: E402
from stable_baselines3 import PPO, SAC  # noqa: E402

from st3m.cli.main import main  # noqa: E402
from st3m.control.onnx_policy import OnnxPolicy  # noqa: E402
from st3m.envs.observation import OBS_DIM  # noqa: E402
from st3m.envs.vec import HoverVecEnv  # noqa: E402
from st3m.errors import St3mError  # noqa: E402
from st3m.export.c_header import c_float, export_c  # noqa: E402
from st3m.export.onnx import export_onnx  # noqa: E402
from st3m.sim.params import DEFAULT_VEHICLE, load_vehicle  # noqa: E402
from st3m.train.policy import policy_kwargs  # noqa: E402


def hover_ppo(**kw) -> PPO:
    pk = policy_kwargs()
    pk.update(kw.pop("policy_kwargs", {}))
    return PPO(
        "MlpPolicy", HoverVecEnv(load_vehicle(), 2, seed=0), policy_kwargs=pk, seed=0, device="cpu", **kw
    )


@pytest.fixture(scope="module")
def onnx_path(tmp_path_factory):
    return export_onnx(hover_ppo(), tmp_path_factory.mktemp("ok"), run_id="ok")["path"]


# --------------------------------------------------------------------------- missing / foreign files
def test_missing_model_path(tmp_path):
    with pytest.raises(St3mError, match="does not exist"):
        export_onnx(tmp_path / "nope.zip", tmp_path)
    with pytest.raises(St3mError, match="does not exist"):
        export_c(tmp_path / "runs" / "nope", tmp_path)


def test_run_folder_without_model(tmp_path):
    (tmp_path / "run").mkdir()
    with pytest.raises(St3mError, match="no final_model.zip"):
        export_onnx(tmp_path / "run", tmp_path / "out")
    assert not (tmp_path / "out" / "policy.onnx").exists()


def test_not_a_zip(tmp_path):
    p = tmp_path / "model.zip"
    p.write_text("hello")
    with pytest.raises(St3mError, match="not a stable-baselines3 model"):
        export_onnx(p, tmp_path)


def test_sac_zip_is_refused(tmp_path):
    m = SAC("MlpPolicy", gym.make("Pendulum-v1"), seed=0, device="cpu", buffer_size=10, learning_starts=0)
    m.save(tmp_path / "sac.zip")
    with pytest.raises(St3mError, match="PPO"):
        export_onnx(tmp_path / "sac.zip", tmp_path)


def test_vehicle_hash_mismatch_and_vecnormalize(tmp_path):
    run = tmp_path / "r"
    run.mkdir()
    hover_ppo().save(run / "final_model.zip")
    shutil.copy(DEFAULT_VEHICLE, run / "vehicle.toml")
    cfg = {"run_id": "r", "vehicle_sha256": "0" * 64, "st3m_version": "0.1.0"}
    (run / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(St3mError, match="not the one run"):
        export_onnx(run, tmp_path / "out")
    cfg["vehicle_sha256"] = load_vehicle().sha256
    (run / "config.json").write_text(json.dumps(cfg))
    (run / "vecnormalize.pkl").write_bytes(b"x")
    with pytest.raises(St3mError, match="VecNormalize"):
        export_onnx(run, tmp_path / "out")
    (run / "vecnormalize.pkl").unlink()
    assert export_onnx(run, tmp_path / "out")["metadata"]["st3m.run_id"] == "r"


# --------------------------------------------------------------------------- unsupported models
@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"policy_kwargs": {"activation_fn": torch.nn.ReLU}}, "ReLU"),
        ({"use_sde": True}, "use_sde"),
        ({"policy_kwargs": {"squash_output": True}, "use_sde": True}, "squash_output"),
    ],
)
def test_unsupported_policy_kind(tmp_path, kw, match):
    with pytest.raises(St3mError, match=match):
        export_onnx(hover_ppo(**kw), tmp_path)
    with pytest.raises(St3mError, match=match):
        export_c(hover_ppo(**kw), tmp_path, check=False)
    assert not list(tmp_path.iterdir())  # nothing half-written


def test_wrong_observation_and_action_dims(tmp_path):
    m = PPO("MlpPolicy", gym.make("Pendulum-v1"), seed=0, device="cpu", policy_kwargs=policy_kwargs())
    with pytest.raises(St3mError, match="observation space"):
        export_onnx(m, tmp_path)


def test_not_a_model(tmp_path):
    with pytest.raises(St3mError, match="cannot export"):
        export_onnx(42, tmp_path)


def test_non_finite_weight_is_refused(tmp_path):
    m = hover_ppo()
    with torch.no_grad():
        m.policy.action_net.weight[0, 0] = float("nan")
    with pytest.raises(St3mError, match="non-finite"):
        export_c(m, tmp_path, check=False)
    with pytest.raises(St3mError, match="non-finite"):
        c_float(float("inf"))


def test_c_float_literals():
    assert c_float(1.0) == "1.0f"
    assert c_float(-0.0) == "-0.0f"
    assert c_float(1e-5) == "9.99999975e-06f"
    x = np.float32(0.1)
    assert np.float32(c_float(x)[:-1]) == x


# --------------------------------------------------------------------------- OnnxPolicy
def test_onnx_policy_missing_file(tmp_path):
    with pytest.raises(St3mError, match="does not exist"):
        OnnxPolicy(tmp_path / "policy.onnx")


def test_onnx_policy_garbage_file(tmp_path):
    p = tmp_path / "policy.onnx"
    p.write_bytes(b"\x00not onnx")
    with pytest.raises(St3mError, match="not a loadable ONNX model"):
        OnnxPolicy(p)


@pytest.mark.parametrize("shape", [(OBS_DIM - 1,), (3, OBS_DIM + 1), (2, 4, OBS_DIM), ()])
def test_onnx_policy_wrong_observation_length(onnx_path, shape):
    pol = OnnxPolicy(onnx_path)
    with pytest.raises(St3mError, match="observation has shape"):
        pol.command(np.zeros(shape, np.float32))


def test_onnx_policy_layout_mismatch(onnx_path, tmp_path):
    with pytest.raises(St3mError, match="observation layout"):
        OnnxPolicy(onnx_path, expected_layout="st3m-obs-v0:something-else")
    m = onnx.load(onnx_path)
    for p in m.metadata_props:
        if p.key == "st3m.obs_layout":
            p.value = "st3m-obs-v2:other"
    changed = tmp_path / "other_layout.onnx"
    onnx.save_model(m, str(changed))
    with pytest.raises(St3mError, match="observation layout"):
        OnnxPolicy(changed)
    assert OnnxPolicy(changed, expected_layout=None).obs_layout == "st3m-obs-v2:other"
    del m.metadata_props[:]
    bare = tmp_path / "bare.onnx"
    onnx.save_model(m, str(bare))
    with pytest.raises(St3mError, match="no st3m.obs_layout"):
        OnnxPolicy(bare)


# --------------------------------------------------------------------------- CLI
def test_cli_errors(tmp_path, capsys):
    assert main(["export", "--out", str(tmp_path)]) == 2
    assert "--onnx" in capsys.readouterr().err
    assert main(["export", "--onnx", "--model", str(tmp_path / "missing"), "--out", str(tmp_path)]) == 2
    assert "does not exist" in capsys.readouterr().err
