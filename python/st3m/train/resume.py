"""What ``st3m train --resume CKPT`` continues: the checkpoint's run, its settings, curriculum, airframe
and network.

A checkpoint is ``runs/NAME/final_model.zip`` or ``runs/NAME/checkpoints/{k_XX,latest}.zip``, each
with a ``.json`` sidecar of the same name holding the curriculum state it was saved in (runs older than
the sidecars kept the final state in ``config.json`` only). Its run folder is the first of the
checkpoint's folder and the one above that holds a ``config.json`` or a ``vehicle.toml``.

A resumed run continues the checkpoint as it was trained:

* the curriculum (k, K, threshold, window, history) is the sidecar's, else the run config's;
  a K other than the curriculum's, or ``--direct`` on a curriculum below K, is refused (for another
  K, start a new run);
* the network keeps the checkpoint's hidden-tanh kernel (``PPO.load`` restores it); another kernel
  is refused rather than recorded while not applied;
* without ``--vehicle`` it trains on the run's own ``vehicle.toml``; a vehicle file that hashes
  otherwise is refused (the policy was trained for another airframe) unless ``other_vehicle`` is
  set, to fine-tune it for that airframe, into a new run folder;
* the reward scale and cruise length carry over unless given (:data:`RESUMED_FIELDS`).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from st3m.errors import St3mError
from st3m.train.curriculum import Curriculum

__all__ = [
    "RESUMED_FIELDS",
    "run_folder",
    "resume_settings",
    "resume_curriculum",
    "resume_vehicle",
    "checkpoint_tanh_kernel",
    "check_resume",
    "resumed_defaults",
]

# The settings a resumed run keeps from the run it continues unless told otherwise (they change what PPO
# learns from), and the values runs made before each field existed trained with. (The tanh kernel is the
# checkpoint's own, see checkpoint_tanh_kernel.)
RESUMED_FIELDS = {"reward_scale": 1.0, "cruise_max_steps": 1000}


def run_folder(checkpoint: str | Path) -> Path | None:
    """The run folder of ``checkpoint`` (see the module docstring); None for a loose checkpoint."""
    ck = Path(checkpoint)
    for folder in (ck.parent, ck.parent.parent):
        if (folder / "config.json").is_file() or (folder / "vehicle.toml").is_file():
            return folder
    return None


def resume_settings(checkpoint: str | Path) -> dict[str, Any]:
    """The :data:`RESUMED_FIELDS` of the run that wrote ``checkpoint`` (its ``config.json``, found beside
    ``final_model.zip`` or one folder above ``checkpoints/k_XX.zip``); {} when no run config is found.

    A run config that predates a field gives that field's old value (runs before the reward scale
    trained at 1.0 and with 10 s cruise episodes), so resuming one continues it as it was.
    """
    ck = Path(checkpoint)
    for folder in (ck.parent, ck.parent.parent):
        f = folder / "config.json"
        if f.is_file():
            try:
                saved = json.loads(f.read_text())["config"]
                if not isinstance(saved, dict):
                    raise TypeError("its 'config' is not a table")
            except (ValueError, KeyError, TypeError) as exc:
                raise St3mError(f"{f} is not an st3m run config ({exc}); pass --reward-scale and "
                                "--cruise-max-steps explicitly, or remove it") from exc  # fmt: skip
            return {k: saved.get(k, old) for k, old in RESUMED_FIELDS.items()}
    return {}


def resume_curriculum(checkpoint: str | Path) -> Curriculum | None:
    """The curriculum to resume ``checkpoint`` with: its sidecar (``k_XX.json``, ``latest.json``,
    ``final_model.json``), else, for a ``final_model.zip`` of a run older than its sidecar, the state its
    run's ``config.json`` recorded; None when neither exists (the curriculum then starts again at k = 0,
    or at K with ``direct``). An unreadable one is refused: resuming must not silently restart a
    finished curriculum."""
    ck = Path(checkpoint)
    sources = ((ck.with_suffix(".json"), "checkpoint sidecar"), (ck.parent / "config.json", "run config"))
    for f, where in sources:
        if not f.is_file():
            continue
        try:
            state = json.loads(f.read_text()).get("curriculum")
            if state is None and where == "run config":
                return None  # an old run that had not finished: its config holds no curriculum
            if not isinstance(state, dict):
                raise TypeError("its 'curriculum' is not a table")
            return Curriculum.from_state_dict(state)
        except (ValueError, TypeError, AttributeError, KeyError) as exc:
            raise St3mError(f"{f} ({where}) holds no readable curriculum state ({exc}); repair or remove it "
                            "(the curriculum then restarts at k = 0, or at k = K with --direct), or resume "
                            "from another checkpoint in the run's checkpoints/ folder") from exc  # fmt: skip
    return None


def resume_vehicle(checkpoint: str | Path) -> Path | None:
    """The vehicle file the run of ``checkpoint`` trained on (its ``vehicle.toml``); None if there is none."""
    folder = run_folder(checkpoint)
    f = None if folder is None else folder / "vehicle.toml"
    return f if f is not None and f.is_file() else None


def _run_vehicle_sha256(checkpoint: Path) -> tuple[str, str] | None:
    """(sha256, where) of the airframe the run of ``checkpoint`` trained on, if known."""
    f = resume_vehicle(checkpoint)
    if f is not None:
        return hashlib.sha256(f.read_bytes()).hexdigest(), str(f)
    folder = run_folder(checkpoint)
    if folder is not None and (folder / "config.json").is_file():
        try:
            sha = json.loads((folder / "config.json").read_text()).get("vehicle_sha256")
        except (ValueError, AttributeError):
            return None  # unreadable: resume_settings / resume_curriculum say so
        if isinstance(sha, str) and sha:
            return sha, str(folder / "config.json")
    return None


def checkpoint_tanh_kernel(checkpoint: str | Path) -> str:
    """The hidden-tanh kernel (:data:`st3m.train.policy.TANH_KERNELS`) the network in ``checkpoint``
    computes with; a checkpoint saved without the setting used torch's."""
    import torch
    from stable_baselines3.common.save_util import load_from_zip_file

    from st3m.train.policy import SigmoidTanh

    try:
        data, _, _ = load_from_zip_file(checkpoint, device="cpu", load_data=True)
        fn = (data.get("policy_kwargs") or {}).get("activation_fn", torch.nn.Tanh)
    except Exception as exc:  # a damaged zip raises anything from zipfile, pickle or torch
        raise St3mError(f"{checkpoint} is not a readable stable-baselines3 checkpoint ({exc}); resume from "
                        "runs/NAME/final_model.zip or a zip in runs/NAME/checkpoints/") from exc  # fmt: skip
    if isinstance(fn, type) and issubclass(fn, SigmoidTanh):
        return "sigmoid"
    if fn is torch.nn.Tanh:
        return "torch"
    raise St3mError(f"{checkpoint}'s network uses activation {fn!r}, not an st3m policy's tanh; "
                    "resume from a checkpoint st3m train wrote")  # fmt: skip


def check_resume(cfg: Any, checkpoint: Path, vehicle_sha256: str, out: Path,
                 other_vehicle: bool = False) -> Curriculum | None:  # fmt: skip
    """Refuse a resume of ``checkpoint`` with TrainConfig ``cfg`` that would not continue it as trained
    (module docstring); returns the curriculum state to continue (None: none recorded)."""
    kernel = checkpoint_tanh_kernel(checkpoint)
    if cfg.tanh_kernel != kernel:
        raise St3mError(f"{checkpoint}'s network computes its hidden tanh with the {kernel!r} kernel and "
                        f"a resumed run keeps it: drop --tanh-kernel or pass --tanh-kernel {kernel} "
                        f"(to train with {cfg.tanh_kernel!r}, start a new run)")  # fmt: skip
    run = _run_vehicle_sha256(checkpoint)
    if run is not None and run[0] != vehicle_sha256:
        if not other_vehicle:
            raise St3mError(f"{cfg.vehicle} (sha256 {vehicle_sha256[:12]}) is not the airframe {checkpoint} "
                            f"was trained on ({run[1]}, sha256 {run[0][:12]}): the policy was trained for "
                            "another airframe. Drop --vehicle to continue on the run's own vehicle.toml, "
                            "or pass --other-vehicle to fine-tune it for this one "
                            "(into a new --out folder)")  # fmt: skip
        folder = run_folder(checkpoint)
        if folder is not None and folder.resolve() == out.resolve():
            raise St3mError(f"{out} holds the run trained on {run[1]}; fine-tuning for another airframe "
                            "(--other-vehicle) goes into a new --out folder")  # fmt: skip
    state = resume_curriculum(checkpoint)
    if state is not None:
        if cfg.k_max != state.k_max:
            raise St3mError(f"{checkpoint} continues a curriculum with K = {state.k_max} (at k = {state.k}); "
                            f"drop --k-max or pass --k-max {state.k_max} (for another K, start a new "
                            "run)")  # fmt: skip
        if cfg.direct and not state.done:
            raise St3mError(f"--direct trains at k = K from the start, but {checkpoint}'s curriculum is at "
                            f"k = {state.k} of K = {state.k_max}: drop --direct to continue the curriculum, "
                            "or start a new run with --direct")  # fmt: skip
    return state


def resumed_defaults(checkpoint: str | Path, given: dict[str, Any]) -> dict[str, Any]:
    """The TrainConfig fields a resume of ``checkpoint`` takes from it where ``given`` (field -> value,
    None when not given) has none: the run's :data:`RESUMED_FIELDS`, the curriculum's K (``k_max``),
    the network's ``tanh_kernel`` and the run's ``vehicle`` file (what ``st3m train --resume`` uses)."""
    missing = {k for k, v in given.items() if v is None}
    kept: dict[str, Any] = {}
    if missing & RESUMED_FIELDS.keys():
        kept.update({k: v for k, v in resume_settings(checkpoint).items() if k in missing})
    if "k_max" in missing:
        state = resume_curriculum(checkpoint)
        if state is not None:
            kept["k_max"] = state.k_max
    if "tanh_kernel" in missing:
        kept["tanh_kernel"] = checkpoint_tanh_kernel(checkpoint)
    own = resume_vehicle(checkpoint) if "vehicle" in missing else None
    if own is not None:
        kept["vehicle"] = str(own)
    return kept
