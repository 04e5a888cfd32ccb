"""``st3m export --onnx [--c] [--model RUN_OR_ZIP] [--out export/]``: ship the trained policy."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import Annotated

import typer

from st3m.cli.common import JsonOpt, VehicleOpt, console, print_json
from st3m.errors import St3mError
from st3m.paths import EXPORT_DIR, REPO_ROOT, check_output_dir, check_output_path

RUNS_DIR = REPO_ROOT / "runs"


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
    ] = EXPORT_DIR,
    force: Annotated[
        bool, typer.Option("--force", help="Replace policy.onnx / st3m_policy.h already in --out.")
    ] = False,
    vehicle: VehicleOpt = None,
    run_id: Annotated[
        str | None, typer.Option("--run-id", help="Override the run id in the metadata.")
    ] = None,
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
    if json:
        print_json(res)
        return
    con = console()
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
