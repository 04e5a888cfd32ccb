"""Run an exported ``policy.onnx`` with onnxruntime: the ground station's and evaluation's policy.

Only onnxruntime is needed (no torch, no onnx), so the ground-station install
can fly. The model's metadata says which observation layout it was trained
on; :class:`OnnxPolicy` refuses a model whose layout differs from the one the
caller will feed it (by default :data:`st3m.envs.observation.OBS_LAYOUT`,
what :func:`build_observation` produces) and a model whose outputs are not the
st3m command.

A small batch (up to :data:`FAST_MAX_BATCH` vehicles: the ground station flies one) runs the same
weights in the compiled kernel of :mod:`st3m.control.onnx_mlp` instead of an onnxruntime session
call, which costs more than the arithmetic; the kernel is used only when the file is the graph
``st3m export`` writes and the two agree within :data:`~st3m.control.onnx_mlp.PARITY_TOL` on probe
observations at load (:attr:`OnnxPolicy.engine` says which one runs).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from st3m.control.onnx_mlp import PARITY_TOL, MlpWeights, mlp_forward, read_mlp
from st3m.envs.observation import OBS2_DIM, OBS2_HIGH, OBS2_LAYOUT, OBS_DIM, OBS_HIGH, OBS_LAYOUT
from st3m.errors import St3mError
from st3m.sim.actions import COMMAND_NAMES
from st3m.sim.params import VehicleParams

__all__ = ["OnnxPolicy", "FAST_MAX_BATCH"]

FAST_MAX_BATCH = 8  # vehicles: up to this batch the compiled kernel runs, above it onnxruntime
_PROBES = 512  # random observations the kernel must match onnxruntime on at load


class OnnxPolicy:
    """``command(obs)``: (N, 20) float32 observations -> (N, 5) float32 commands.

    Commands are ``throttle_1..3`` (fraction, 0..1) and ``tilt_1..2`` (rad),
    already clipped and mapped by the vehicle's ActionMap inside the graph.
    """

    def __init__(self, path: str | Path, expected_layout: str | None = OBS_LAYOUT, threads: int = 1) -> None:
        try:
            import onnxruntime as ort
        except ImportError as exc:  # pragma: no cover - onnxruntime is a core dependency
            raise St3mError("running an ONNX policy needs onnxruntime: pip install onnxruntime") from exc
        self.path = Path(path)
        if not self.path.is_file():
            raise St3mError(
                f"policy file {self.path} does not exist; export one with "
                "`st3m export --onnx --model runs/NAME --out export/` (the shipped policy is "
                "st3m.paths.SHIPPED_POLICY)"
            )
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = int(threads)
        opts.inter_op_num_threads = 1
        opts.log_severity_level = 3
        try:
            self._sess = ort.InferenceSession(str(self.path), opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own Fail/InvalidGraph/InvalidProtobuf types
            raise St3mError(f"{self.path} is not a loadable ONNX model: {exc}") from exc
        self.metadata: dict[str, str] = dict(self._sess.get_modelmeta().custom_metadata_map)
        layout = self.metadata.get("st3m.obs_layout")
        if layout is None:
            raise St3mError(
                f"{self.path} carries no st3m.obs_layout metadata: it was not written by `st3m export`; "
                "re-export the policy with `st3m export --onnx`"
            )
        if expected_layout is not None and layout != expected_layout:
            raise St3mError(
                f"{self.path} was trained on observation layout {layout!r}, but this program builds "
                f"{expected_layout!r}; re-export a policy trained with this st3m version"
            )
        names = self.metadata.get("st3m.command_names", "")
        if names != ",".join(COMMAND_NAMES):
            raise St3mError(
                f"{self.path} outputs commands {names!r}, expected {','.join(COMMAND_NAMES)!r}; re-export it"
            )
        inputs = self._sess.get_inputs()
        outputs = [o.name for o in self._sess.get_outputs()]
        dim = OBS2_DIM if layout == OBS2_LAYOUT else OBS_DIM  # the layout fixes the width
        if len(inputs) != 1 or inputs[0].shape[-1] != dim or "command" not in outputs:
            raise St3mError(
                f"{self.path} has inputs {[i.name for i in inputs]} / outputs {outputs}; expected one "
                f"(N, {dim}) input and a 'command' output (re-export with `st3m export --onnx`)"
            )
        self._input = inputs[0].name
        self._outputs = ["command"] + (["action"] if "action" in outputs else [])
        self.obs_layout = layout
        self.obs_dim = dim
        self.act_dim = len(COMMAND_NAMES)
        self._mlp = self._checked_mlp(OBS2_HIGH if layout == OBS2_LAYOUT else OBS_HIGH)
        self.engine = "numba" if self._mlp is not None else "onnxruntime"

    def _checked_mlp(self, bound: np.ndarray) -> MlpWeights | None:
        """The file's MLP for the kernel when it is the exported graph and agrees with onnxruntime
        within PARITY_TOL on random observations a little beyond the layout's bounds (else None)."""
        mlp = read_mlp(self.path)
        if mlp is None or mlp.obs_dim != self.obs_dim or mlp.act_dim != self.act_dim:
            return None
        rng = np.random.default_rng(0)
        x = (rng.uniform(-1.2, 1.2, (_PROBES, self.obs_dim)) * bound).astype(np.float32)
        x[0] = 0.0
        want = self._sess.run(self._outputs, {self._input: x})
        got = mlp_forward(mlp, x)
        for w, g in zip(want, got, strict=False):
            if not np.abs(g.astype(np.float64) - w).max() <= PARITY_TOL:
                return None
        return mlp

    # --- metadata
    @property
    def vehicle_name(self) -> str:
        return self.metadata.get("st3m.vehicle_name", "")

    @property
    def vehicle_sha256(self) -> str:
        return self.metadata.get("st3m.vehicle_sha256", "")

    def vehicle_mismatch(self, vehicle: VehicleParams) -> str | None:
        """Why ``vehicle`` is not the vehicle file this policy was trained for, or None when it is.

        Compares the sha256 of the vehicle file recorded at export (``st3m.vehicle_sha256``) with
        ``vehicle.sha256``; a model or a vehicle that records no hash (built in memory) gives None.
        """
        want, have = self.vehicle_sha256, vehicle.sha256
        if not want or not have or want == have:
            return None
        return (
            f"policy {self.path} was trained for vehicle {self.vehicle_name!r} (file sha256 "
            f"{want[:12]}...) but flies {vehicle.name!r} from {vehicle.source} (sha256 {have[:12]}...): "
            "its thrust, mass and limits may differ from what it learnt; fly the vehicle file it was "
            "trained on, or train a policy for this one (`st3m train --vehicle FILE`)"
        )

    @property
    def run_id(self) -> str:
        return self.metadata.get("st3m.run_id", "")

    @property
    def st3m_version(self) -> str:
        return self.metadata.get("st3m.st3m_version", "")

    @property
    def command_units(self) -> tuple[str, ...]:
        return tuple(self.metadata.get("st3m.command_units", "").split(","))

    # --- inference
    def _check(self, obs: np.ndarray) -> tuple[np.ndarray, bool]:
        x = obs if isinstance(obs, np.ndarray) else np.asarray(obs)
        single = x.ndim == 1
        if single:
            x = x[None, :]
        if x.ndim != 2 or x.shape[1] != self.obs_dim:
            raise St3mError(
                f"observation has shape {np.shape(obs)}, expected ({self.obs_dim},) or (N, {self.obs_dim}) "
                f"(layout {self.obs_layout}); build it with st3m.envs.observation.build_observation"
            )
        return np.ascontiguousarray(x, dtype=np.float32), single

    def _run(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self._mlp is not None and x.shape[0] <= FAST_MAX_BATCH:
            return mlp_forward(self._mlp, x)
        cmd, act = self._sess.run(["command", "action"], {self._input: x})
        return cmd, act

    def command(self, obs: np.ndarray) -> np.ndarray:
        """(N, 20) -> (N, 5) float32 commands; a single (20,) observation gives (5,)."""
        x, single = self._check(obs)
        if self._mlp is not None and x.shape[0] <= FAST_MAX_BATCH:
            out = mlp_forward(self._mlp, x)[0]
        else:
            out = self._sess.run(["command"], {self._input: x})[0]
        return out[0] if single else out

    def act(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """-> (command, action): the action in [-1, 1] is the next observation's ``prev_action``."""
        if "action" not in self._outputs:
            raise St3mError(f"{self.path} has no 'action' output; re-export it with `st3m export --onnx`")
        x, single = self._check(obs)
        cmd, act = self._run(x)
        return (cmd[0], act[0]) if single else (cmd, act)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.command(obs)

    def __repr__(self) -> str:
        return f"OnnxPolicy({str(self.path)!r}, run_id={self.run_id!r}, vehicle={self.vehicle_name!r})"
