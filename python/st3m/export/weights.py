"""What the exporters export: the trained policy reduced to float32 weights, the action map and metadata.

Both exporters (:mod:`st3m.export.onnx`, :mod:`st3m.export.c_header`) start
from one :class:`PolicyWeights`, so the ONNX graph and the C header are the
same network by construction. :func:`load_policy` accepts

* a trained run folder ``runs/NAME/`` (``final_model.zip``, ``config.json``,
  ``vehicle.toml``; the vehicle copy must hash to ``config["vehicle_sha256"]``),
* a stable-baselines3 ``.zip`` (inside a run folder: that run's vehicle and id;
  elsewhere: ``vehicle`` or the default vehicle, ``run_id`` or the file stem),
* an in-memory ``PPO`` (tests, notebooks).

Supported kind (:mod:`st3m.train.policy`): SB3 ``MlpPolicy`` with tanh hidden
layers, a diagonal Gaussian without state-dependent exploration, no output
squashing, no ``VecNormalize``, observation ``(OBS_DIM,)`` and action ``(5,)``
in [-1, 1]. The deterministic command is::

    h_0 = obs;  h_k = tanh(W_k h_{k-1} + b_k);  a = W_out h_L + b_out
    command = offset + scale * clip(a, -1, 1)          (ActionMap, per vehicle)

An asymmetric actor-critic (:class:`st3m.train.asym.AsymmetricActorCriticPolicy`, whose critic
also reads privileged inputs appended to the observation) is exported too: only its actor, whose
first layer reads the first ``actor_obs_dim`` entries, so the exported input is that width and
layout. Anything else is refused with :class:`~st3m.errors.St3mError` rather than
exported wrong.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import st3m
from st3m.envs.observation import OBS2_DIM, OBS2_LAYOUT, OBS_DIM, OBS_LAYOUT
from st3m.errors import St3mError
from st3m.sim.actions import ACTION_NAMES, COMMAND_NAMES, COMMAND_UNITS, ActionMap
from st3m.sim.params import VehicleParams, load_vehicle

__all__ = [
    "ACT_DIM",
    "PolicyWeights",
    "load_policy",
    "load_sb3_model",
    "reference_command",
    "actor_obs_dim",
    "METADATA_KEYS",
]

ACT_DIM = len(COMMAND_NAMES)
MODEL_FILE = "final_model.zip"
CONFIG_FILE = "config.json"
VEHICLE_FILE = "vehicle.toml"

# Metadata carried by policy.onnx (metadata_props) and, as macros, by the C header.
METADATA_KEYS = (
    "st3m.obs_layout",
    "st3m.obs_dim",
    "st3m.action_names",
    "st3m.command_names",
    "st3m.command_units",
    "st3m.command_low",
    "st3m.command_high",
    "st3m.vehicle_name",
    "st3m.vehicle_sha256",
    "st3m.run_id",
    "st3m.st3m_version",
    "st3m.train_st3m_version",
    "st3m.hidden",
)


@dataclass(frozen=True)
class PolicyWeights:
    """The deterministic policy as float32 arrays.

    ``weights[k]`` is ``(out_k, in_k)`` (torch ``Linear`` layout), ``biases[k]``
    ``(out_k,)``; every layer but the last is followed by tanh. ``action_map``
    is the vehicle's :class:`ActionMap`, applied after the clip to [-1, 1].
    """

    weights: tuple[np.ndarray, ...]
    biases: tuple[np.ndarray, ...]
    action_map: ActionMap
    metadata: dict[str, str] = field(default_factory=dict)

    @property
    def scale(self) -> np.ndarray:
        """(5,) float32 command per unit action."""
        return self.action_map.scale.astype(np.float32)

    @property
    def offset(self) -> np.ndarray:
        """(5,) float32 command at action 0."""
        return self.action_map.offset.astype(np.float32)

    @property
    def obs_dim(self) -> int:
        return int(self.weights[0].shape[1])

    @property
    def act_dim(self) -> int:
        return int(self.weights[-1].shape[0])

    @property
    def hidden(self) -> tuple[int, ...]:
        return tuple(int(w.shape[0]) for w in self.weights[:-1])

    @property
    def macs(self) -> int:
        """Multiply-accumulates of one forward pass (the affine layers)."""
        return int(sum(w.size for w in self.weights))

    @property
    def n_tanh(self) -> int:
        return int(sum(self.hidden))

    @property
    def n_params(self) -> int:
        return int(sum(w.size + b.size for w, b in zip(self.weights, self.biases, strict=True)))

    def command(self, obs: np.ndarray) -> np.ndarray:
        """(M, obs_dim) observations -> (M, act_dim) commands, computed in float64 from the float32
        weights: the reference the exported C header is checked against (``st3m export --c``)."""
        h = np.asarray(obs, dtype=np.float64)
        last = len(self.weights) - 1
        for k, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = h @ w.astype(np.float64).T + b.astype(np.float64)
            if k < last:
                h = np.tanh(h)
        return self.action_map.to_command(h)


# --------------------------------------------------------------------------- loading
def load_sb3_model(path: Path):
    """Load a stable-baselines3 PPO ``.zip`` on the CPU, or raise St3mError saying why not."""
    if not path.is_file():
        raise St3mError(f"model file {path} does not exist; train one with `st3m train` or pass --model")
    if not zipfile.is_zipfile(path):
        raise St3mError(f"{path} is not a stable-baselines3 model (.zip saved by model.save())")
    try:
        from stable_baselines3 import PPO
    except ImportError as exc:  # pragma: no cover - ground-station installs
        raise St3mError("exporting needs stable-baselines3 and onnx: pip install 'st3m[train]'") from exc
    try:
        return PPO.load(str(path), device="cpu")
    except Exception as exc:  # SB3 raises KeyError/ValueError/pickle errors for foreign zips
        raise St3mError(
            f"{path} could not be loaded as a stable-baselines3 PPO model ({type(exc).__name__}: {exc}); "
            "export supports PPO MlpPolicy models saved by `st3m train`"
        ) from exc


def _resolve(
    model_or_path: Any, vehicle: VehicleParams | str | Path | None, run_id: str | None
) -> tuple[Any, VehicleParams, str, str]:
    """-> (model, vehicle, run_id, training st3m version)."""
    if not isinstance(model_or_path, str | Path):
        if not hasattr(model_or_path, "policy"):
            raise St3mError(
                f"cannot export a {type(model_or_path).__name__}: pass a run folder, a .zip or a PPO model"
            )
        v = vehicle if isinstance(vehicle, VehicleParams) else load_vehicle(vehicle)
        return model_or_path, v, run_id or "unsaved", st3m.__version__
    p = Path(model_or_path)
    if not p.exists():
        raise St3mError(
            f"{p} does not exist; pass a trained run folder (runs/NAME/ with {MODEL_FILE}) or a model .zip"
        )
    run_dir: Path | None = None
    if p.is_dir():
        run_dir = p
        zip_path = p / MODEL_FILE
        if not zip_path.is_file():
            raise St3mError(f"run folder {p} has no {MODEL_FILE}; is training finished?")
    else:
        zip_path = p
        if (p.parent / CONFIG_FILE).is_file():
            run_dir = p.parent
    cfg: dict[str, Any] = {}
    if run_dir is not None:
        if (run_dir / "vecnormalize.pkl").exists():
            raise St3mError(
                f"{run_dir} has vecnormalize.pkl: VecNormalize is not supported by the exporter "
                "(st3m policies see the already-scaled observation; retrain without VecNormalize)"
            )
        cfg_path = run_dir / CONFIG_FILE
        if not cfg_path.is_file():
            raise St3mError(f"run folder {run_dir} has no {CONFIG_FILE}; it is needed for the run id")
        try:
            cfg = json.loads(cfg_path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise St3mError(f"{cfg_path} is not valid JSON: {exc}") from exc
        if vehicle is None:
            vpath = run_dir / VEHICLE_FILE
            if not vpath.is_file():
                raise St3mError(f"run folder {run_dir} has no {VEHICLE_FILE} (the vehicle it was trained on)")
            vehicle = vpath
    v = vehicle if isinstance(vehicle, VehicleParams) else load_vehicle(vehicle)
    want = cfg.get("vehicle_sha256")
    if want and v.sha256 and want != v.sha256:
        raise St3mError(
            f"vehicle {v.source} (sha256 {v.sha256[:12]}...) is not the one run {run_dir} was trained on "
            f"(sha256 {str(want)[:12]}...); export with the run's own vehicle.toml"
        )
    rid = run_id or str(cfg.get("run_id") or (run_dir.name if run_dir else zip_path.stem))
    version = str(cfg.get("st3m_version") or "unknown")
    return load_sb3_model(zip_path), v, rid, version


# observation width -> layout: v1 (the paper's, ST3M) or v2 (the track policy's)
LAYOUTS = {OBS_DIM: OBS_LAYOUT, OBS2_DIM: OBS2_LAYOUT}


def actor_obs_dim(policy: Any) -> int:
    """The observation width the exported actor reads: the policy's whole observation, or for an
    asymmetric actor-critic its ``actor_obs_dim`` leading entries."""
    return int(getattr(policy, "actor_obs_dim", policy.observation_space.shape[0]))


def _check_supported(model: Any) -> None:
    import torch
    from gymnasium import spaces
    from stable_baselines3.common.distributions import DiagGaussianDistribution
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.torch_layers import FlattenExtractor

    pol = model.policy
    name = type(pol).__name__
    if not isinstance(pol, ActorCriticPolicy):
        raise St3mError(f"unsupported policy {name}: export supports SB3 PPO 'MlpPolicy' (ActorCriticPolicy)")
    if getattr(pol, "squash_output", False):
        raise St3mError("unsupported policy: squash_output=True (tanh-squashed actions); train with it off")
    if getattr(pol, "use_sde", False):
        raise St3mError("unsupported policy: use_sde=True (gSDE); train with use_sde=False")
    if not isinstance(pol.action_dist, DiagGaussianDistribution):
        raise St3mError(f"unsupported action distribution {type(pol.action_dist).__name__}: need Box actions")
    if not isinstance(pol.pi_features_extractor, FlattenExtractor):
        raise St3mError(
            f"unsupported features extractor {type(pol.pi_features_extractor).__name__}: "
            "export supports 'MlpPolicy' (FlattenExtractor) only"
        )
    obs_space, act_space = pol.observation_space, pol.action_space
    if (
        not isinstance(obs_space, spaces.Box)
        or len(obs_space.shape) != 1
        or actor_obs_dim(pol) not in LAYOUTS
        or actor_obs_dim(pol) > obs_space.shape[0]
    ):
        raise St3mError(
            f"policy observation space is {obs_space}, expected Box of shape ({OBS_DIM},) (st3m obs "
            f"layout v1) or ({OBS2_DIM},) (v2, the track policy)"
        )
    if not isinstance(act_space, spaces.Box) or act_space.shape != (ACT_DIM,):
        raise St3mError(f"policy action space is {act_space}, expected Box of shape ({ACT_DIM},)")
    if not (np.all(act_space.low == -1.0) and np.all(act_space.high == 1.0)):
        raise St3mError("policy action space must be [-1, 1] (the ActionMap input range)")
    layers = list(pol.mlp_extractor.policy_net)
    for i, m in enumerate(layers):
        want = torch.nn.Linear if i % 2 == 0 else torch.nn.Tanh
        if not isinstance(m, want):
            raise St3mError(
                f"unsupported policy network: layer {i} is {type(m).__name__}, expected {want.__name__} "
                "(export supports Linear/Tanh MLPs: policy_kwargs activation_fn=torch.nn.Tanh)"
            )
    if len(layers) % 2:
        raise St3mError("unsupported policy network: the hidden MLP does not end with an activation")
    first = layers[0].in_features if layers else pol.action_net.in_features
    if first != actor_obs_dim(pol):
        raise St3mError(
            f"unsupported policy network: its actor reads {first} inputs but the policy declares "
            f"{actor_obs_dim(pol)} (a features extractor other than the identity?)"
        )
    if not isinstance(pol.action_net, torch.nn.Linear) or pol.action_net.out_features != ACT_DIM:
        raise St3mError(f"unsupported action head {pol.action_net}: expected Linear(..., {ACT_DIM})")


def load_policy(
    model_or_path: Any,
    vehicle: VehicleParams | str | Path | None = None,
    run_id: str | None = None,
) -> tuple[PolicyWeights, Any]:
    """Resolve and validate a policy; returns ``(weights, sb3_model)``.

    ``vehicle`` overrides the run's vehicle (and must then hash the same as the
    run's ``vehicle_sha256``); ``run_id`` overrides the id from ``config.json``.
    """
    model, v, rid, train_version = _resolve(model_or_path, vehicle, run_id)
    _check_supported(model)
    pol = model.policy
    linears = [m for m in pol.mlp_extractor.policy_net if hasattr(m, "weight")] + [pol.action_net]
    ws, bs = [], []
    dim = actor_obs_dim(pol)
    prev = dim
    for k, lin in enumerate(linears):
        w = lin.weight.detach().cpu().numpy().astype(np.float32)
        b = (
            lin.bias.detach().cpu().numpy().astype(np.float32)
            if lin.bias is not None
            else np.zeros(w.shape[0], np.float32)
        )
        if w.shape[1] != prev:
            raise St3mError(f"layer {k} takes {w.shape[1]} inputs but the previous layer gives {prev}")
        if not (np.isfinite(w).all() and np.isfinite(b).all()):
            raise St3mError(f"layer {k} has non-finite weights (NaN/inf); the model is broken, retrain it")
        ws.append(np.ascontiguousarray(w))
        bs.append(np.ascontiguousarray(b))
        prev = w.shape[0]
    amap = ActionMap.from_vehicle(v)
    meta = {
        "st3m.obs_layout": LAYOUTS[dim],
        "st3m.obs_dim": str(dim),
        "st3m.action_names": ",".join(ACTION_NAMES),
        "st3m.command_names": ",".join(COMMAND_NAMES),
        "st3m.command_units": ",".join(COMMAND_UNITS),
        "st3m.command_low": ",".join(f"{x:.9g}" for x in amap.command_low),
        "st3m.command_high": ",".join(f"{x:.9g}" for x in amap.command_high),
        "st3m.vehicle_name": v.name,
        "st3m.vehicle_sha256": v.sha256,
        "st3m.run_id": rid,
        "st3m.st3m_version": st3m.__version__,
        "st3m.train_st3m_version": train_version,
        "st3m.hidden": ",".join(str(w.shape[0]) for w in ws[:-1]),
    }
    pw = PolicyWeights(
        weights=tuple(ws),
        biases=tuple(bs),
        action_map=amap,
        metadata=meta,
    )
    return pw, model


def reference_command(model: Any, amap: ActionMap, obs: np.ndarray) -> np.ndarray:
    """The trained policy itself: SB3 ``predict(deterministic=True)`` then the ActionMap; (N, 5) float32."""
    act, _ = model.predict(np.asarray(obs, np.float32), deterministic=True)
    return amap.to_command(act).astype(np.float32)
