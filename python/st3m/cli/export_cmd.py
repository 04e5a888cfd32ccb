"""``st3m export --onnx [--c] [--model RUN_OR_ZIP] [--out export/]``: ship the trained policy.

Paths are relative to the current folder (``runs/``, ``export/``); the policy shipped with st3m is
package data (``st3m.paths.POLICY_DIR``), replaced by exporting into that folder (``--out``).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import Annotated

import typer

from st3m.cli.common import JsonOpt, VehicleOpt, console, print_json
from st3m.errors import St3mError
from st3m.paths import check_output_dir, check_output_path

RUNS_DIR = Path("runs")  # in the current folder, where `st3m train` puts its runs


def latest_run(runs_dir: Path = RUNS_DIR) -> Path:
    """The run folder whose final_model.zip is newest."""
    done = sorted(runs_dir.glob("*/final_model.zip"), key=lambda p: p.stat().st_mtime)
    if not done:
        raise St3mError(f"no trained run under {runs_dir}; train one with `st3m train` or pass --model")
    return done[-1].parent


def export(
    onnx: Annotated[bool, typer.Option("--onnx", help="Write policy.onnx (ground station).")] = False,
    c: Annotated[bool, typer.Option("--c", help="Write st3m_policy.h (firmware).")] = False,
    model: Annotated[
        Path | None,
        typer.Option("--model", help="Run folder runs/NAME or a model .zip (default: the newest run)."),
    ] = None,
    out: Annotated[
        Path,
        typer.Option(
            "--out",
            help="Output folder. policy.onnx and st3m_policy.h are written together or not at all; "
            "existing ones are refused unless --force.",
        ),
    ] = Path("export"),
    force: Annotated[
        bool, typer.Option("--force", help="Replace policy.onnx / st3m_policy.h already in --out.")
    ] = False,
    vehicle: VehicleOpt = None,
    run_id: Annotated[
        str | None, typer.Option("--run-id", help="Override the run id in the metadata.")
    ] = None,
    acceptance: Annotated[
        bool,
        typer.Option(
            "--acceptance/--no-acceptance",
            help="Fly the exported policy through the hover acceptance (100 randomised hovers, a few "
            "seconds) and warn when it fails.",
        ),
    ] = True,
    json: JsonOpt = False,
) -> None:
    """Export the trained policy, clip and action mapping included, and check it against PyTorch."""
    if not (onnx or c):
        raise St3mError("nothing to do: give --onnx and/or --c")
    from st3m.export.c_header import HEADER_FILE
    from st3m.export.onnx import ONNX_FILE
    from st3m.export.weights import load_policy

    names = ([ONNX_FILE] if onnx else []) + ([HEADER_FILE] if c else [])
    check_output_dir(out, "export folder")
    for name in names:  # before the work: an unwritable or occupied output fails in one line, at once
        check_output_path(out / name, "exported file", overwrite=force)
    src = model if model is not None else latest_run()
    pw, sb3 = load_policy(src, vehicle=vehicle, run_id=run_id)
    res: dict = {"model": str(src), "run_id": pw.metadata["st3m.run_id"], "macs": pw.macs}
    res.update(_write_pair(out, onnx, c, sb3, pw))
    res["warnings"] = readiness_warnings(src, vehicle, sb3, acceptance, res)
    for w in res["warnings"]:
        typer.secho(f"warning: {w}", err=True, fg=typer.colors.YELLOW)
    if json:
        print_json(res)
        return
    con = console()
    if "acceptance" in res:
        a = res["acceptance"]
        con.print(f"hover acceptance: {a['successes']}/{a['episodes']} held, "
                  f"{'passed' if a['passed'] else 'FAILED'}")  # fmt: skip
    con.print(
        f"policy {res['run_id']} from {src}: {pw.obs_dim} -> {' -> '.join(map(str, pw.hidden))} -> "
        f"{pw.act_dim}, {pw.macs} MACs, {pw.n_tanh} tanh"
    )
    if onnx:
        o = res["onnx"]
        con.print(f"wrote {o['path']}  (onnxruntime vs PyTorch: max |diff| {o['max_abs_diff']:.2e})")
    if c:
        h = res["c"]
        con.print(f"wrote {h['path']}  (compiles with: {', '.join(h['compiled_with'])}; C vs the policy: "
                  f"max |diff| {h['c_max_abs_diff']:.2e} with {', '.join(h['c_checked_with'])})")  # fmt: skip
        if h["missing"]:
            con.print(f"  not checked with (not installed): {', '.join(h['missing'])}")
        if "flash_bytes" in h:
            con.print(
                f"  Cortex-M7 (arm-none-eabi-gcc -O2): flash {h['flash_bytes']} bytes "
                f"(text {h['text']}, data {h['data']}, bss {h['bss']}), stack {h['stack_bytes']} bytes"
            )


def curriculum_warning(src: Path) -> str | None:
    """Why the run ``src`` (a folder or a model in one) has not finished its curriculum, or None.

    Reads the run's ``config.json``: ``curriculum.k`` below ``curriculum.k_max`` means training stopped
    before the target's random walk reached its full range K. A bare model zip (no config.json beside
    it) records nothing and gives None.
    """
    import json

    run = src if src.is_dir() else src.parent
    try:
        cfg = json.loads((run / "config.json").read_text())
        cur = cfg["curriculum"]
        k, k_max = float(cur["k"]), float(cur["k_max"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if k >= k_max:
        return None
    steps = cfg.get("timesteps_done")
    done = f" after {int(steps):,} steps" if isinstance(steps, int | float) else ""
    return (
        f"run {run} stopped at curriculum k = {k:g} m of K = {k_max:g} m{done}: it never trained on the "
        f"full target range; train on (`st3m train --resume {run / 'final_model.zip'} --out {run}`) "
        "before flying it"
    )


def readiness_warnings(src: Path, vehicle: Path | None, sb3, acceptance: bool, res: dict) -> list[str]:
    """The warnings for a policy exported before it is ready: the curriculum never reached K, or (with
    ``acceptance``) the hover acceptance fails. The acceptance flies the written ONNX when there is
    one, else the PyTorch policy; its counts go into ``res["acceptance"]``."""
    out = [w for w in [curriculum_warning(Path(src))] if w]
    if not acceptance:
        return out
    from st3m.control.st3m_controller import ST3MController
    from st3m.eval.acceptance import hover_acceptance
    from st3m.sim.params import load_vehicle

    run = Path(src) if Path(src).is_dir() else Path(src).parent
    vpath = vehicle if vehicle is not None else (run / "vehicle.toml" if (run / "vehicle.toml").is_file()
                                                 else None)  # fmt: skip
    veh = load_vehicle(vpath)
    from st3m.control.track import TrackController
    from st3m.envs.observation import OBS2_DIM
    from st3m.export.weights import actor_obs_dim

    cls = TrackController if actor_obs_dim(sb3.policy) == OBS2_DIM else ST3MController
    if "onnx" in res:
        ctrl = cls.from_onnx(veh, res["onnx"]["path"])
    else:
        ctrl = cls.from_sb3(veh, sb3)
    acc = hover_acceptance(ctrl, veh)
    res["acceptance"] = {k: acc[k] for k in ("episodes", "successes", "passed", "crashed")}
    if not acc["passed"]:
        c = acc["criteria"]
        out.append(
            f"the policy fails the hover acceptance: {acc['successes']}/{acc['episodes']} randomised "
            f"hovers held {c['hold_s']:g} s within {c['radius_m']:g} m ({c['pass_percent']} needed), "
            f"{acc['crashed']} crashed; it is not ready to fly: train it longer"
        )
    return out


def _write_pair(out: Path, onnx: bool, c: bool, sb3, pw) -> dict:
    """Export into a temporary folder inside ``out``, then rename the files into ``out``: a failed
    export (parity, compiler, disk) leaves the old pair as it was, never a new ONNX beside an old
    header. Returns ``{"onnx": ..., "c": ...}`` with the final paths."""
    res: dict = {}
    tmp = Path(tempfile.mkdtemp(prefix=".st3m-export-", dir=out))
    try:
        if onnx:
            from st3m.export.onnx import export_onnx

            res["onnx"] = export_onnx(sb3, tmp, weights=pw)
            res["onnx"].pop("metadata", None)
        if c:
            from st3m.export.c_header import export_c

            res["c"] = export_c(None, tmp, weights=pw)
        for r in res.values():  # same file system: each rename is atomic, and both follow the work
            final = out / Path(r["path"]).name
            os.replace(r["path"], final)
            r["path"] = str(final)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return res


def register(app: typer.Typer) -> None:
    app.command("export")(export)
