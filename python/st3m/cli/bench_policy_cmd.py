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
        typer.Option(
            "--model", help="Run folder or .zip (default: newest run, else an untrained net of the shape)."
        ),
    ] = None,
    json: JsonOpt = False,
) -> None:
    """Per-call latency at batch 1 of policy.onnx (onnxruntime, 1 thread) and of the C header."""
    from st3m.cli.export_cmd import latest_run
    from st3m.errors import St3mError
    from st3m.export.bench import bench_policy
    from st3m.export.c_header import export_c
    from st3m.export.onnx import export_onnx
    from st3m.export.weights import load_policy

    if model is None:
        try:
            model = latest_run()
        except St3mError:
            model = None
    if model is None:
        from stable_baselines3 import PPO

        from st3m.envs.vec import HoverVecEnv
        from st3m.sim.params import load_vehicle
        from st3m.train.policy import policy_kwargs

        env = HoverVecEnv(load_vehicle(), 1, seed=0)
        src: object = PPO("MlpPolicy", env, policy_kwargs=policy_kwargs(), seed=0, device="cpu")
        label = "untrained policy of the shipped shape (no run found)"
    else:
        src, label = model, str(model)
    pw, sb3 = load_policy(src)
    with tempfile.TemporaryDirectory(prefix="st3m_bench_") as td:
        export_onnx(sb3, td, weights=pw)
        h = export_c(None, td, weights=pw, check=False)
        res = bench_policy(Path(td) / "policy.onnx", pw, h["path"])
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

