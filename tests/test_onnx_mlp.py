"""The compiled MLP the ground station runs an exported policy with agrees with onnxruntime."""

from __future__ import annotations

import numpy as np
import pytest

from st3m.control.onnx_mlp import PARITY_TOL, mlp_forward, read_mlp
from st3m.control.onnx_policy import FAST_MAX_BATCH, OnnxPolicy
from st3m.envs.observation import OBS2_HIGH, OBS2_LAYOUT, OBS_HIGH
from st3m.export.onnx import PARITY_TOL as EXPORT_PARITY_TOL
from st3m.paths import SHIPPED_POLICY, SHIPPED_TRACK_POLICY

SHIPPED = [(SHIPPED_POLICY, None, OBS_HIGH), (SHIPPED_TRACK_POLICY, OBS2_LAYOUT, OBS2_HIGH)]


def _policy(path, layout):
    return OnnxPolicy(path) if layout is None else OnnxPolicy(path, expected_layout=layout)


def test_one_tolerance_for_export_and_run_time():
    assert PARITY_TOL == EXPORT_PARITY_TOL == 1e-5


@pytest.mark.parametrize(("path", "layout", "bound"), SHIPPED)
def test_kernel_matches_onnxruntime_on_shipped_policies(path, layout, bound):
    pol = _policy(path, layout)
    assert pol.engine == "numba"
    rng = np.random.default_rng(7)
    x = (rng.uniform(-1.0, 1.0, (4000, pol.obs_dim)) * bound).astype(np.float32)
    want_cmd, want_act = pol._sess.run(["command", "action"], {pol._input: x})
    cmd, act = mlp_forward(read_mlp(path), x)
    assert cmd.dtype == act.dtype == np.float32 and cmd.shape == (4000, 5)
    assert np.abs(cmd - want_cmd).max() <= PARITY_TOL
    assert np.abs(act - want_act).max() <= PARITY_TOL
    assert np.all(np.abs(act) <= 1.0)
    # the known answer of a layer-by-layer numpy forward pass (float64), within float32 rounding
    m = read_mlp(path)
    h = x[:50].astype(np.float64)
    for k, (w, b) in enumerate(zip(m.weights, m.biases, strict=True)):
        h = h @ w.T + b
        if k < len(m.weights) - 1:
            h = np.tanh(h)
    ref = np.clip(h, -1.0, 1.0) * m.scale + m.offset
    assert np.abs(cmd[:50] - ref).max() <= 1e-6


@pytest.mark.parametrize(("path", "layout", "bound"), SHIPPED)
def test_small_batches_take_the_kernel_and_agree(path, layout, bound):
    pol = _policy(path, layout)
    rng = np.random.default_rng(3)
    for n in (1, FAST_MAX_BATCH, FAST_MAX_BATCH + 1):
        x = (rng.uniform(-1.0, 1.0, (n, pol.obs_dim)) * bound).astype(np.float32)
        want = pol._sess.run(["command"], {pol._input: x})[0]
        assert np.abs(pol.command(x) - want).max() <= PARITY_TOL
        cmd, act = pol.act(x)
        assert cmd.shape == act.shape == (n, 5)
    one = pol.command(x[0])
    assert one.shape == (5,)


def test_nan_in_gives_nan_out_like_onnxruntime():
    """A NaN observation must stay NaN (the supervisor refuses it), never be clipped into a command."""
    pol = OnnxPolicy(SHIPPED_POLICY)
    x = np.zeros((1, pol.obs_dim), np.float32)
    x[0, 4] = np.nan
    assert np.all(np.isnan(pol.command(x)))
    assert np.all(np.isnan(pol._sess.run(["command"], {pol._input: x})[0]))


def test_a_foreign_graph_runs_on_onnxruntime(tmp_path):
    """A graph of another shape (here: a Relu where the export writes Tanh) is not read as the MLP."""
    onnx = pytest.importorskip("onnx")
    model = onnx.load(str(SHIPPED_POLICY))
    for node in model.graph.node:
        if node.op_type == "Tanh":
            node.op_type = "Relu"
            break
    p = tmp_path / "relu.onnx"
    onnx.save(model, str(p))
    assert read_mlp(p) is None
    pol = OnnxPolicy(p)
    assert pol.engine == "onnxruntime"
    x = np.zeros((1, pol.obs_dim), np.float32)
    assert pol.command(x).shape == (1, 5)


def test_read_mlp_refuses_what_is_not_an_export(tmp_path):
    p = tmp_path / "junk.onnx"
    p.write_bytes(b"\x0a\x05hello\xff\xff\xff")
    assert read_mlp(p) is None
    q = tmp_path / "trunc.onnx"
    q.write_bytes(SHIPPED_POLICY.read_bytes()[:1000])
    assert read_mlp(q) is None
