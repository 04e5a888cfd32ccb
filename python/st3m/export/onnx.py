"""``policy.onnx``: raw observation in, actuator command out, for the ground station.

The graph is built from the weights with ``onnx.helper`` (standard operators
only, opset 17 by default)::

    obs (N, 20) float32
      -> [Gemm(transB=1) -> Tanh] x hidden layers -> Gemm(transB=1)   action_net(policy_net(obs))
      -> Clip(-1, 1)                               = "action" (N, 5), the S_prev of the next observation
      -> Mul(scale) -> Add(offset)                 = "command" (N, 5): throttle 0..1 x3, tilt rad x2

stable-baselines3's own export recipe stops at the Gemm and leaves the clip
and the action mapping to the caller, which is how a ground station ends up
flying unscaled actions; here both are in the graph. The observation needs no
normalisation (st3m trains without VecNormalize; :func:`build_observation`
already scales it). Metadata (``metadata_props``) carries the observation
layout, the command names and units, the vehicle and its file hash, the run
id and the st3m version; :class:`st3m.control.onnx_policy.OnnxPolicy` refuses
a model whose layout differs from what it will feed it.

After writing, :func:`export_onnx` runs ``onnx.checker`` and compares
onnxruntime against the PyTorch policy on a fixed set of observations (edge
cases plus random points over the observation box), refusing to leave a file
that disagrees by more than ``PARITY_TOL``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from st3m.control.onnx_mlp import PARITY_TOL as RUN_PARITY_TOL
from st3m.envs.observation import OBS2_DIM, OBS2_HIGH, OBS2_LOW, OBS_HIGH, OBS_LOW
from st3m.errors import St3mError
from st3m.export.weights import PolicyWeights, load_policy, reference_command
from st3m.sim.actions import COMMAND_NAMES, ActionMap
from st3m.sim.params import VehicleParams

__all__ = ["ONNX_FILE", "PARITY_TOL", "build_onnx_model", "export_onnx", "verify_onnx", "check_observations",
           "weights_from_onnx"]  # fmt: skip

ONNX_FILE = "policy.onnx"
PARITY_TOL = RUN_PARITY_TOL  # max abs difference on any command, any observation (one value: onnx_mlp)
MIN_OPSET = 17
INPUT_NAME = "obs"
OUTPUT_NAME = "command"
ACTION_OUTPUT_NAME = "action"


def build_onnx_model(pw: PolicyWeights, opset: int = MIN_OPSET):
    """PolicyWeights -> checked ``onnx.ModelProto`` (not yet written)."""
    try:
        import onnx
        from onnx import TensorProto, helper, numpy_helper
    except ImportError as exc:  # pragma: no cover - ground-station installs
        raise St3mError("exporting ONNX needs the onnx package: pip install 'st3m[train]'") from exc
    if opset < MIN_OPSET:
        raise St3mError(f"opset {opset} is too old; use opset >= {MIN_OPSET}")

    inits = []
    nodes = []
    x = INPUT_NAME
    n_layers = len(pw.weights)
    for k, (w, b) in enumerate(zip(pw.weights, pw.biases, strict=True)):
        inits.append(numpy_helper.from_array(w.astype(np.float32), f"W{k}"))
        inits.append(numpy_helper.from_array(b.astype(np.float32), f"b{k}"))
        y = f"gemm{k}"
        nodes.append(helper.make_node("Gemm", [x, f"W{k}", f"b{k}"], [y], name=f"Gemm{k}", transB=1))
        if k < n_layers - 1:
            nodes.append(helper.make_node("Tanh", [y], [f"tanh{k}"], name=f"Tanh{k}"))
            y = f"tanh{k}"
        x = y
    inits += [
        numpy_helper.from_array(np.array(-1.0, np.float32), "clip_min"),
        numpy_helper.from_array(np.array(1.0, np.float32), "clip_max"),
        numpy_helper.from_array(pw.scale, "command_scale"),
        numpy_helper.from_array(pw.offset, "command_offset"),
    ]
    nodes += [
        helper.make_node("Clip", [x, "clip_min", "clip_max"], [ACTION_OUTPUT_NAME], name="ClipAction"),
        helper.make_node("Mul", [ACTION_OUTPUT_NAME, "command_scale"], ["scaled"], name="Scale"),
        helper.make_node("Add", ["scaled", "command_offset"], [OUTPUT_NAME], name="Offset"),
    ]
    graph = helper.make_graph(
        nodes,
        "st3m_policy",
        [helper.make_tensor_value_info(INPUT_NAME, TensorProto.FLOAT, ["batch", pw.obs_dim])],
        [
            helper.make_tensor_value_info(OUTPUT_NAME, TensorProto.FLOAT, ["batch", pw.act_dim]),
            helper.make_tensor_value_info(ACTION_OUTPUT_NAME, TensorProto.FLOAT, ["batch", pw.act_dim]),
        ],
        initializer=inits,
    )
    model = helper.make_model(
        graph,
        opset_imports=[helper.make_opsetid("", opset)],
        producer_name="st3m",
        producer_version=pw.metadata.get("st3m.st3m_version", ""),
        doc_string=(
            "st3m hover policy: input 'obs' = raw observation (st3m.obs_layout), "
            "output 'command' = actuator command (st3m.command_names / st3m.command_units), "
            "output 'action' = clipped action in [-1, 1] (the next observation's prev_action)"
        ),
    )
    model.ir_version = min(model.ir_version, 9)  # readable by onnxruntime >= 1.17 (the pinned floor)
    helper.set_model_props(model, dict(pw.metadata))
    try:
        onnx.checker.check_model(model, full_check=True)
    except Exception as exc:  # onnx.checker.ValidationError, shape inference errors
        raise St3mError(f"generated ONNX graph failed onnx.checker: {exc}") from exc
    return model


def weights_from_onnx(path: str | Path) -> PolicyWeights:
    """Read the weights back from a ``policy.onnx`` written by :func:`build_onnx_model`.

    The layers are the ``W{k}``/``b{k}`` initializers, the action map the one recorded in the metadata
    (``st3m.command_low``/``st3m.command_high``), the metadata the model's. Lets a shipped ``.onnx``
    be benchmarked or turned into a C header without the training run. Raises :class:`St3mError` for
    a file that is not such a model.
    """
    try:
        import onnx
        from onnx import numpy_helper
    except ImportError as exc:  # pragma: no cover - ground-station installs
        raise St3mError("reading ONNX weights needs the onnx package: pip install 'st3m[train]'") from exc
    p = Path(path)
    if not p.is_file():
        raise St3mError(f"policy file {p} does not exist")
    try:
        model = onnx.load(str(p))
    except Exception as exc:  # onnx raises DecodeError and friends
        raise St3mError(f"{p} is not an ONNX model: {exc}") from None
    inits = {t.name: numpy_helper.to_array(t) for t in model.graph.initializer}
    meta = {m.key: m.value for m in model.metadata_props}
    ws, bs = [], []
    while f"W{len(ws)}" in inits and f"b{len(ws)}" in inits:
        ws.append(np.ascontiguousarray(inits[f"W{len(ws)}"], np.float32))
        bs.append(np.ascontiguousarray(inits[f"b{len(bs)}"], np.float32))
    try:
        low = [float(x) for x in meta["st3m.command_low"].split(",")]
        high = [float(x) for x in meta["st3m.command_high"].split(",")]
    except (KeyError, ValueError):
        low = high = []
    if not ws or len(low) != len(COMMAND_NAMES) or len(high) != len(COMMAND_NAMES):
        raise St3mError(f"{p} is not a policy written by `st3m export --onnx` (no W0/b0 layers or command "
                        "range in its metadata); export it again")  # fmt: skip
    return PolicyWeights(tuple(ws), tuple(bs), ActionMap(mu_min=low[3], mu_max=high[3]), meta)


def check_observations(n_random: int = 2000, seed: int = 0, dim: int = 20) -> np.ndarray:
    """(M, dim) float32: edge cases (zeros, the observation box corners, far outside it) + random points
    (``dim`` 20: observation v1, 32: v2)."""
    rng = np.random.default_rng(seed)
    lo, hi = (OBS2_LOW, OBS2_HIGH) if dim == OBS2_DIM else (OBS_LOW, OBS_HIGH)
    lo, hi = lo.astype(np.float64), hi.astype(np.float64)
    edge = [
        np.zeros_like(lo),
        lo,
        hi,
        hi * np.where(np.arange(lo.size) % 2, 1.0, -1.0),
        10 * hi,
        -10 * hi,
        1e3 * hi,
        -1e3 * hi,
        np.full_like(lo, 1e30),
    ]
    rand = rng.uniform(1.5 * lo, 1.5 * hi, (n_random, lo.size))
    return np.vstack([np.array(edge), rand]).astype(np.float32)


def verify_onnx(path: Path, model: Any, pw: PolicyWeights, obs: np.ndarray | None = None) -> float:
    """Max abs difference between onnxruntime on ``path`` and the PyTorch policy on ``obs``."""
    from st3m.control.onnx_policy import OnnxPolicy

    obs = check_observations(dim=pw.obs_dim) if obs is None else np.asarray(obs, np.float32)
    got = OnnxPolicy(path, expected_layout=None).command(obs)
    want = reference_command(model, pw.action_map, obs)
    return float(np.max(np.abs(got.astype(np.float64) - want)))


def export_onnx(
    model_or_path: Any,
    out_dir: str | Path,
    *,
    vehicle: VehicleParams | str | Path | None = None,
    run_id: str | None = None,
    filename: str = ONNX_FILE,
    opset: int = MIN_OPSET,
    verify: bool = True,
    weights: PolicyWeights | None = None,
) -> dict[str, Any]:
    """Write ``out_dir/policy.onnx`` from a run folder, a ``.zip`` or a PPO model.

    Returns ``{"path", "max_abs_diff", "macs", "metadata"}``. Raises
    :class:`St3mError` for an unsupported or missing model, and (``verify``)
    when onnxruntime disagrees with PyTorch by more than :data:`PARITY_TOL`.
    ``weights`` (from :func:`load_policy`) skips loading; ``model_or_path`` is
    then the SB3 model they came from, used for the verification.
    """
    import onnx

    if weights is not None:
        pw, model = weights, model_or_path
    else:
        pw, model = load_policy(model_or_path, vehicle=vehicle, run_id=run_id)
    proto = build_onnx_model(pw, opset=opset)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / filename
    tmp = path.with_suffix(path.suffix + ".tmp")
    onnx.save_model(proto, str(tmp))
    diff = float("nan")
    if verify:
        try:
            diff = verify_onnx(tmp, model, pw)
        except Exception:
            tmp.unlink(missing_ok=True)
            raise
        if not diff <= PARITY_TOL:
            tmp.unlink(missing_ok=True)
            raise St3mError(
                f"ONNX export disagrees with the PyTorch policy by {diff:.3g} > {PARITY_TOL:g}; "
                "this is an exporter bug, please report it with the model"
            )
    tmp.replace(path)
    return {"path": str(path), "max_abs_diff": diff, "macs": pw.macs, "metadata": dict(pw.metadata)}
