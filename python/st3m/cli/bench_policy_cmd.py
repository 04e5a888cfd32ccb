"""``st3m bench policy``: latency of the exported policy (onnxruntime, C on the host, Cortex-M7 estimate)."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Annotated

import typer

from st3m.cli.common import JsonOpt, console, print_json

GOALS_US = {"c_host_us": 2.0, "onnxruntime_us": 50.0, "m7_us_at_600mhz": 25.0}


def policy(
    model: Annotated[
        Path | None,
        typer.Option("--model", help="Run folder or .zip to export and time (needs the [train] extra)."),
    ] = None,
    policy_file: Annotated[
        Path | None,
        typer.Option(
            "--policy",
            help="An exported policy.onnx to time (default: the one shipped with st3m).",
            show_default=False,
        ),
    ] = None,
    json: JsonOpt = False,
) -> None:
    """Per-call latency at batch 1 of policy.onnx (onnxruntime, 1 thread) and of the C header."""
    from st3m.errors import St3mError
    from st3m.export.bench import bench_policy
    from st3m.export.c_header import export_c
    from st3m.export.onnx import export_onnx, weights_from_onnx
    from st3m.export.weights import load_policy
    from st3m.paths import SHIPPED_POLICY

    if model is not None and policy_file is not None:
        raise St3mError("give --model (a training run) or --policy (an exported .onnx), not both")
    with tempfile.TemporaryDirectory(prefix="st3m_bench_") as td:
        if model is not None:
            pw, sb3 = load_policy(model)
            export_onnx(sb3, td, weights=pw)
            onnx_path, label = Path(td) / "policy.onnx", str(model)
        else:
            onnx_path = policy_file if policy_file is not None else SHIPPED_POLICY
            pw = weights_from_onnx(onnx_path)  # the header is generated from the file's own weights
            label = str(onnx_path) if policy_file is not None else f"the shipped policy ({onnx_path.name})"
        h = export_c(None, td, weights=pw, check=False)
        res = bench_policy(onnx_path, pw, h["path"])
    res["model"] = label
    res["goals_us"] = GOALS_US
    if json:
        print_json(res)
        return
    c = console()
    c.print(
        f"policy: {label}; {pw.obs_dim}-{'-'.join(map(str, pw.hidden))}-{pw.act_dim}, "
        f"{res['macs']} MACs, {res['n_tanh']} tanh"
    )
    rows = [
        ("onnxruntime session.run, batch 1, 1 thread", res["onnxruntime_us"], "onnxruntime_us"),
        ("OnnxPolicy.command, batch 1", res["onnx_policy_command_us"], None),
        ("C st3m_policy_forward on the host (cc -O2)", res["c_host_us"], "c_host_us"),
        ("Cortex-M7 @ 600 MHz, estimate", res["m7_us_at_600mhz"], "m7_us_at_600mhz"),
    ]
    for name, us, goal in rows:
        g = f"  (goal <= {GOALS_US[goal]:g} us: {'ok' if us <= GOALS_US[goal] else 'MISSED'})" if goal else ""
        c.print(f"{name:<46} {us:9.3f} us{g}")
    c.print(
        f"  M7 cycles {res['m7_cycles']}: MAC loops {res['m7_mac_cycles']} "
        f"({res['m7_cycles_per_mac']:.2f}/MAC), tanh {res['m7_tanh_cycles']} "
        f"(<= {res['m7_tanh_cycles_per_call']}/call), other {res['m7_other_cycles']}"
    )
    c.print(f"  model: {res['m7_model']}")
