"""Export parity: PyTorch policy == onnxruntime == the C header, over real rollouts and edge cases.

Until a trained model is committed the policy is an untrained PPO with its
weights perturbed, so that outputs are non-trivial: some actions saturate
beyond [-1, 1] (the clip matters), others do not (the slope matters).
"""

from __future__ import annotations

import ctypes
import json
import re
import shutil
import subprocess

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("onnx")

import onnx  # noqa: E402
import torch  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402

from st3m.cli.main import main  # noqa: E402
from st3m.control.onnx_policy import OnnxPolicy  # noqa: E402
from st3m.envs.observation import OBS_DIM, OBS_HIGH, OBS_LAYOUT, OBS_LOW  # noqa: E402
from st3m.envs.task import HoverTask, TaskConfig  # noqa: E402
from st3m.envs.vec import HoverVecEnv  # noqa: E402
from st3m.errors import St3mError  # noqa: E402
from st3m.export.c_header import (  # noqa: E402
    ARM_FLAGS,
    HOST_FLAGS,
    blocked_weights,
    c_commands,
    c_float,
    check_header,
    compile_host_library,
    export_c,
    verify_header,
)
from st3m.export.onnx import PARITY_TOL, check_observations, export_onnx  # noqa: E402
from st3m.export.weights import load_policy  # noqa: E402
from st3m.paths import FIRMWARE_DIR, POLICY_DIR  # noqa: E402
from st3m.sim.actions import COMMAND_NAMES, COMMAND_UNITS, ActionMap  # noqa: E402
from st3m.sim.params import DEFAULT_VEHICLE, load_vehicle  # noqa: E402
from st3m.train.policy import policy_kwargs  # noqa: E402

pytestmark = pytest.mark.slow  # trains a policy and exports it

N_ROLLOUT = 10_000
TOL = 1e-5  # the issue's bound, per output
ARM = "arm-none-eabi-gcc"


def perturbed_model(seed: int = 0) -> PPO:
    m = PPO(
        "MlpPolicy",
        HoverVecEnv(load_vehicle(), 8, seed=seed),
        policy_kwargs=policy_kwargs(),
        seed=seed,
        device="cpu",
    )
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in m.policy.parameters():
            p.add_(0.3 * torch.randn(p.shape, generator=g))
    return m


def write_run(model: PPO, d):
    v = load_vehicle()
    d.mkdir(parents=True, exist_ok=True)
    model.save(d / "final_model.zip")
    shutil.copy(DEFAULT_VEHICLE, d / "vehicle.toml")
    cfg = {
        "run_id": "test-run-7",
        "vehicle_file": str(DEFAULT_VEHICLE),
        "vehicle_sha256": v.sha256,
        "vehicle_name": v.name,
        "st3m_version": "0.1.0",
    }
    (d / "config.json").write_text(json.dumps(cfg))
    return d


@pytest.fixture(scope="module")
def model():
    return perturbed_model()


@pytest.fixture(scope="module")
def run_dir(model, tmp_path_factory):
    return write_run(model, tmp_path_factory.mktemp("runs") / "r7")


@pytest.fixture(scope="module")
def exported(run_dir, tmp_path_factory):
    """The CLI's path: a run folder exported with --onnx --c."""
    out = tmp_path_factory.mktemp("export")
    assert main(["export", "--onnx", "--c", "--model", str(run_dir), "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def rollout_obs(model):
    """(10000, 20): the policy flying HoverTask with domain randomisation (crashes reset)."""
    task = HoverTask(load_vehicle(), 100, TaskConfig(randomize=True, k=2.0), seed=3)
    obs = task.reset().copy()
    out = []
    for _ in range(N_ROLLOUT // task.n):
        out.append(obs.copy())
        act, _ = model.predict(obs, deterministic=True)
        obs, _, term, trunc, _ = task.step(act)
        done = np.flatnonzero(term | trunc)
        obs = task.reset(done).copy() if len(done) else obs.copy()
    return np.concatenate(out).astype(np.float32)


def edge_obs() -> np.ndarray:
    lo, hi = OBS_LOW.astype(np.float64), OBS_HIGH.astype(np.float64)
    rng = np.random.default_rng(1)
    corners = rng.choice([-1.0, 1.0], (64, OBS_DIM)) * hi
    rows = [np.zeros(OBS_DIM), lo, hi, 10 * hi, -10 * hi, 1e4 * hi, -1e4 * hi, np.full(OBS_DIM, 1e30)]
    one_hot = np.vstack([np.eye(OBS_DIM) * 50.0, -np.eye(OBS_DIM) * 50.0])
    return np.vstack([np.array(rows), corners, one_hot]).astype(np.float32)


def torch_command(model: PPO, obs: np.ndarray) -> np.ndarray:
    act, _ = model.predict(obs, deterministic=True)
    return ActionMap.from_vehicle(load_vehicle()).to_command(act)


def need(cc: str) -> None:
    if shutil.which(cc) is None:
        pytest.skip(f"{cc} is not installed (CI installs it with `make sysdeps`)")


# --------------------------------------------------------------------------- the fixture is meaningful
def test_rollout_observations_are_real_and_policy_is_nontrivial(model, rollout_obs):
    assert rollout_obs.shape == (N_ROLLOUT, OBS_DIM)
    assert np.isfinite(rollout_obs).all()
    assert len(np.unique(rollout_obs[:, 0])) > N_ROLLOUT // 2  # states differ
    raw = model.policy.action_net(model.policy.mlp_extractor.forward_actor(torch.as_tensor(rollout_obs)))
    raw = raw.detach().numpy()
    saturated = np.abs(raw) > 1.0
    assert 0.05 < saturated.mean() < 0.95, saturated.mean()


# --------------------------------------------------------------------------- parity
@pytest.mark.parametrize("which", ["rollout", "edge"])
def test_onnx_matches_pytorch(model, exported, rollout_obs, which):
    obs = rollout_obs if which == "rollout" else edge_obs()
    got = OnnxPolicy(exported / "policy.onnx").command(obs)
    want = torch_command(model, obs)
    assert got.shape == (len(obs), 5) and got.dtype == np.float32
    assert np.isfinite(got).all()
    diff = np.abs(got.astype(np.float64) - want).max(axis=0)
    assert (diff <= TOL).all(), diff


@pytest.mark.parametrize("cc", ["gcc", "clang"])
def test_c_header_matches_onnx(exported, rollout_obs, tmp_path, cc):
    need(cc)
    lib = ctypes.CDLL(str(compile_host_library(exported / "st3m_policy.h", tmp_path / f"pol_{cc}.so", cc=cc)))
    pol = OnnxPolicy(exported / "policy.onnx")
    for obs in (rollout_obs, edge_obs()):
        got = c_commands(lib, obs)
        want = pol.command(obs)
        diff = np.abs(got.astype(np.float64) - want).max(axis=0)
        assert (diff <= TOL).all(), diff


def test_action_output_is_clipped_action(model, exported, rollout_obs):
    cmd, act = OnnxPolicy(exported / "policy.onnx").act(rollout_obs[:500])
    want, _ = model.predict(rollout_obs[:500], deterministic=True)
    assert np.abs(act - want).max() <= TOL
    assert act.min() == -1.0 and act.max() == 1.0
    amap = ActionMap.from_vehicle(load_vehicle())
    assert np.abs(cmd - amap.to_command(act)).max() <= TOL


def test_export_from_zip_and_object_agree(model, exported, tmp_path):
    r = export_onnx(model, tmp_path / "obj", run_id="x")
    assert r["max_abs_diff"] <= PARITY_TOL
    obs = edge_obs()
    a = OnnxPolicy(r["path"]).command(obs)
    b = OnnxPolicy(exported / "policy.onnx").command(obs)
    np.testing.assert_array_equal(a, b)


# --------------------------------------------------------------------------- the ONNX file
def test_onnx_graph_is_standard_and_carries_metadata(exported):
    m = onnx.load(str(exported / "policy.onnx"))
    onnx.checker.check_model(m, full_check=True)
    assert all(o.domain in ("", "ai.onnx") and o.version >= 17 for o in m.opset_import)
    assert {n.op_type for n in m.graph.node} == {"Gemm", "Tanh", "Clip", "Mul", "Add"}
    assert [o.name for o in m.graph.output] == ["command", "action"]
    batch = m.graph.input[0].type.tensor_type.shape.dim[0]
    assert batch.dim_param and not batch.dim_value  # dynamic batch
    meta = {p.key: p.value for p in m.metadata_props}
    v = load_vehicle()
    assert meta["st3m.obs_layout"] == OBS_LAYOUT
    assert meta["st3m.command_names"] == ",".join(COMMAND_NAMES)
    assert meta["st3m.command_units"] == ",".join(COMMAND_UNITS)
    assert meta["st3m.vehicle_name"] == v.name
    assert meta["st3m.vehicle_sha256"] == v.sha256 and len(v.sha256) == 64
    assert meta["st3m.run_id"] == "test-run-7"
    assert meta["st3m.train_st3m_version"] == "0.1.0"
    assert meta["st3m.st3m_version"]


def test_onnx_policy_exposes_metadata_and_batches(exported):
    pol = OnnxPolicy(exported / "policy.onnx")
    v = load_vehicle()
    assert (pol.vehicle_name, pol.vehicle_sha256, pol.run_id) == (v.name, v.sha256, "test-run-7")
    assert pol.command_units == COMMAND_UNITS
    obs = edge_obs()[:7]
    one = np.stack([pol.command(o) for o in obs])
    np.testing.assert_allclose(one, pol.command(obs), rtol=0, atol=1e-6)
    assert pol.command(obs[0]).shape == (5,)


# --------------------------------------------------------------------------- the C header
def test_export_c_checks_the_header_numerically(model, exported, tmp_path):
    # the CLI's export ran the parity check (it refuses otherwise); a damaged header is refused by it
    pw, _ = load_policy(model)
    res = export_c(model, tmp_path, weights=pw)
    assert res["c_max_abs_diff"] <= PARITY_TOL and res["c_checked_with"]
    text = (tmp_path / "st3m_policy.h").read_text()
    last = len(pw.biases) - 1  # the output layer's first bias, off by 0.5
    m = re.search(rf"static const float st3m_policy_b{last}_\[\d+\] = \{{\s*([^,\s]+)", text)
    assert m is not None and m.group(1) == c_float(float(pw.biases[last][0]))
    bad = text[: m.start(1)] + c_float(float(pw.biases[last][0]) + 0.5) + text[m.end(1) :]
    (tmp_path / "st3m_policy.h").write_text(bad)
    with pytest.raises(St3mError, match="disagrees with the policy"):
        verify_header(tmp_path / "st3m_policy.h", pw)


def test_shipped_header_equals_shipped_onnx(tmp_path):
    # the shipped pair (the ground station flies the ONNX, the firmware the header) is one policy
    need("gcc")
    onnx_path, header = POLICY_DIR / "policy.onnx", POLICY_DIR / "st3m_policy.h"
    pol = OnnxPolicy(onnx_path)
    run = re.search(r'#define ST3M_POLICY_RUN_ID "([^"]*)"', header.read_text())
    assert run is not None and run.group(1) == pol.run_id
    lib = ctypes.CDLL(str(compile_host_library(header, tmp_path / "shipped.so", cc="gcc")))
    obs = np.vstack([check_observations(), edge_obs()])
    diff = np.abs(c_commands(lib, obs).astype(np.float64) - pol.command(obs)).max(axis=0)
    assert (diff <= PARITY_TOL).all(), diff


def test_header_weights_round_trip_exactly(model, exported):
    pw, _ = load_policy(model)
    text = (exported / "st3m_policy.h").read_text()
    for k, (w, b) in enumerate(zip(pw.weights, pw.biases, strict=True)):
        for name, want in ((f"st3m_policy_w{k}_", blocked_weights(w)), (f"st3m_policy_b{k}_", b)):
            body = re.search(rf"static const float {name}\[(\d+)\] = \{{(.*?)\}};", text, re.S)
            assert body is not None, name
            vals = [v.strip() for v in body.group(2).split(",")]
            assert int(body.group(1)) == len(vals) == want.size
            assert all(v.endswith("f") for v in vals)
            got = np.array([np.float32(v[:-1]) for v in vals], np.float32)
            np.testing.assert_array_equal(got.view(np.uint32), want.ravel().view(np.uint32))


def test_header_is_pure(exported):
    text = (exported / "st3m_policy.h").read_text()
    assert re.findall(r"#include\s*<([^>]+)>", text) == ["math.h"]
    assert '#include "' not in text
    for banned in ("malloc", "calloc", "free(", "printf", "static float", "double"):
        assert banned not in text, banned
    # every file-scope object is const
    assert re.findall(r"^static (?!const float|inline)", text, re.M) == []
    assert "void st3m_policy_forward(const float *obs, float *act)" in text
    assert "#define ST3M_POLICY_OBS_DIM 20" in text


def test_header_compiles_cleanly_everywhere(exported):
    for cc in ("gcc", "clang", ARM):
        need(cc)
    res = check_header(exported / "st3m_policy.h")
    assert res["compiled_with"] == ["gcc", "clang", ARM] and res["missing"] == []
    assert 20_000 < res["flash_bytes"] < 40_000  # 5829 floats of weights + code
    assert 0 < res["stack_bytes"] < 2048


def test_header_warnings_are_errors(tmp_path):
    """The check would notice a warning (a header that does not compile cleanly is refused)."""
    need("gcc")
    bad = tmp_path / "bad.h"
    bad.write_text("static int unused_(void) { int x; return 0; }\n")
    unit = tmp_path / "u.c"
    unit.write_text('#include "bad.h"\n')
    res = subprocess.run(
        ["gcc", *HOST_FLAGS, "-c", "-o", str(tmp_path / "u.o"), str(unit)], capture_output=True
    )
    assert res.returncode != 0


@pytest.mark.parametrize("cc", ["gcc", "clang", ARM])
def test_firmware_core_builds_with_exported_header(exported, tmp_path, cc):
    """st3m_fw.c with ST3M_WITH_POLICY includes the real header under the firmware's own warnings."""
    need(cc)
    src = FIRMWARE_DIR / "lib" / "st3m_core" / "src"
    if not (src / "st3m_fw.c").is_file():
        pytest.skip(f"firmware sources not found at {src}")
    flags = list(ARM_FLAGS) if cc == ARM else [*HOST_FLAGS, "-O2"]  # the core's flags (firmware/flags.mk)
    cmd = [cc, *flags, "-DST3M_WITH_POLICY", '-DST3M_POLICY_HEADER="st3m_policy.h"', f"-I{exported}",
           f"-I{src}", "-c", "-o", str(tmp_path / "fw.o"), str(src / "st3m_fw.c")]  # fmt: skip
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr


def test_export_c_reports_costs(model, tmp_path, capsys):
    need(ARM)
    r = export_c(model, tmp_path)
    assert r["macs"] == 20 * 64 + 64 * 64 + 64 * 5
    assert r["flash_bytes"] >= 4 * r["n_params"]  # every weight is in flash


# --------------------------------------------------------------------------- bench (figures, not timed)
def test_bench_policy_json(run_dir, capsys):
    for cc in ("cc", ARM, "arm-none-eabi-objdump"):
        need(cc)
    assert main(["bench", "policy", "--json", "--model", str(run_dir)]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["macs"] == 5696 and res["n_tanh"] == 128
    assert res["onnxruntime_us"] > 0 and res["c_host_us"] > 0
    # every MAC costs at least its weight load and its vfma; the tanh loops are charged per element
    assert res["m7_mac_cycles"] >= 2 * res["macs"]
    assert res["m7_tanh_cycles"] == res["n_tanh"] * res["m7_tanh_cycles_per_call"]
    assert res["m7_tanh_cycles_per_call"] >= 15  # table lookup, 4 fma, sign: not free
    assert res["m7_us_at_600mhz"] == pytest.approx(res["m7_cycles"] / 600.0)


def test_blocked_weights_layout_known_answer():
    """Per output block, input-major: W (3x4) in one block of 3 -> columns of W one after another."""
    w = np.arange(12, dtype=np.float32).reshape(3, 4)
    np.testing.assert_array_equal(blocked_weights(w), [0, 4, 8, 1, 5, 9, 2, 6, 10, 3, 7, 11])
    big = np.arange(20 * 2, dtype=np.float32).reshape(20, 2)  # a block of 16, then one of 4
    got = blocked_weights(big)
    np.testing.assert_array_equal(got[:32], big[:16].T.ravel())
    np.testing.assert_array_equal(got[32:], big[16:].T.ravel())
