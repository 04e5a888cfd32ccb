"""``st3m bench link``: the ground station's loop jitter and per-tick compute at 100 Hz real time;
with ``--sweep-latency``, the largest round trip each controller and mode survives
(:mod:`st3m.link.latency_sweep`)."""

from __future__ import annotations

import math
import os
import sys
import tempfile
from pathlib import Path
from typing import Annotated

import typer

from st3m.cli.common import JsonOpt, console, print_json

__all__ = ["bench_link", "link"]

GOAL_JITTER_P99_US = 1000.0
GOAL_COMPUTE_US = 1000.0


def bench_link(
    controller: str = "st3m",
    policy: Path | None = None,
    seconds: float = 20.0,
    warmup_ticks: int = 100,
) -> dict:
    """Fly ``seconds`` of the transition at real time against a sim-device; returns the figures (us)."""
    from st3m.control.factory import DEFAULT_POLICY, make_controller
    from st3m.link.loop import LinkConfig
    from st3m.link.session import fly_sim
    from st3m.planning.trajectories import load_trajectory
    from st3m.sim.params import load_vehicle

    veh = load_vehicle()
    if controller == "st3m" and not Path(policy or DEFAULT_POLICY).is_file():
        controller = "pid"
    ctrl = make_controller(controller, veh, policy=policy)
    traj = load_trajectory("transition")
    with tempfile.TemporaryDirectory() as d:
        cfg = LinkConfig(port="", status=False, max_flight_s=seconds)
        res, dev = fly_sim(ctrl, traj, veh, Path(d), speed=1.0, link=cfg, tag="bench")
    s = res.stats_obj.summary(skip=warmup_ticks)
    out = {
        "controller": controller,
        "flight_s": seconds,
        "ticks": s["total_us"]["n"],
        "reason": res.reason,
        "jitter_us": s["jitter_us"],
        "compute_us": {k: s[f"{k}_us"] for k in ("decode", "estimate", "policy", "encode", "total")},
        "cpu_us": {k: s[f"cpu_{k}_us"] for k in ("policy", "control")},
        "load_avg": _load_avg(),
        "goals": {"jitter_p99_us": GOAL_JITTER_P99_US, "compute_us": GOAL_COMPUTE_US},
        "device_lockstep": False,
        "device_summary": dev,
    }
    out["meets_goals"] = (
        bool(s["jitter_us"]["p99"] <= GOAL_JITTER_P99_US and s["total_us"]["p99"] <= GOAL_COMPUTE_US)
        if not math.isnan(s["total_us"]["p99"])
        else False
    )
    return out


def _load_avg() -> list[float] | None:
    """The 1, 5 and 15 minute load averages at the end of the flight (None where the OS has none)."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except (AttributeError, OSError):
        return None


def _print_sweep(res: dict) -> None:
    c = console()
    r = res["radio"]
    c.print(
        f"st3m bench link --sweep-latency: {', '.join(res['trajectories'])}, seeds {res['seeds']}; radio: "
        f"jitter {r['jitter_ms']:g} ms, {100 * r['burst_loss']:g}% burst loss "
        f"({r['burst_len']:g}-frame bursts), "
        f"{100 * r['corrupt']:g}% byte corruption, each direction"
    )
    for row, s in zip(res["rows"], res["summary"], strict=True):
        head = f"{s['controller']:5s} {s['mode']:17s}" + (" (recommended)" if s.get("recommended") else "")
        mx = "none" if s["max_rtt_ms"] is None else f"{s['max_rtt_ms']:g} ms"
        fail = s["first_failure"]
        why = f"; fails at {fail['rtt_ms']:g} ms: {'; '.join(fail['why'])}" if fail else ""
        c.print(f"{head} largest round trip held: {mx}{why}")
        ref = row["reference"]["trajectories"]
        for cell in row["cells"]:
            figs = "  ".join(
                f"{t} mean {v['pos_err_mean_m']:.2f} max {v['pos_err_max_m']:.2f} m "
                f"({v['pos_err_mean_m'] / ref[t]['pos_err_mean_m']:.2f}x, rtt {v['rtt_measured_ms']:.0f})"
                for t, v in cell["trajectories"].items()
            )
            c.print(f"    rtt {cell['rtt_ms']:5g} ms {'ok    ' if cell['ok'] else 'FAILED'} {figs}")
        for t, v in s["trajectories"].items():
            ratio = "-" if v["ratio"] is None else f"{v['ratio']:.2f}x"
            c.print(
                f"    {t}: zero-latency mean error {v['ref_pos_err_mean_m']:.2f} m; at the largest: {ratio}"
            )


def sweep_latency(
    controllers: str, modes: str, rtts: str, seeds: int, jitter_ms: float, burst_loss: float,
    corrupt: float, workers: int, trajectories: str = "transition,climb-turn",
) -> dict:  # fmt: skip
    """The sweep of :mod:`st3m.link.latency_sweep` over the parsed options."""
    from st3m.control.factory import CONTROLLER_NAMES
    from st3m.errors import St3mError
    from st3m.link.latency_sweep import Radio, parse_modes, summarise, sweep

    ctrls = [c.strip() for c in controllers.split(",") if c.strip()]
    for c in ctrls:
        if c not in CONTROLLER_NAMES:
            raise St3mError(f"unknown controller {c!r}: choose from {', '.join(CONTROLLER_NAMES)}")
    try:
        grid = [float(x) for x in rtts.split(",") if x.strip()]
    except ValueError as exc:
        raise St3mError(
            f"--rtt-ms takes comma-separated round trips in ms, e.g. 0,40,80,100,120: {exc}"
        ) from None
    if seeds < 1 or workers < 1:
        raise St3mError("--seeds and --workers must be >= 1")
    radio = Radio(0.0, jitter_ms, burst_loss, 4.0, corrupt)
    trajs = [t.strip() for t in trajectories.split(",") if t.strip()]
    rows = sweep(ctrls, parse_modes(modes), trajs, grid, list(range(seeds)), radio, workers,
                 progress=lambda m: print(f"sweep: {m}", file=sys.stderr, flush=True))  # fmt: skip
    return {"radio": {**radio.__dict__}, "trajectories": trajs, "seeds": seeds, "rows": rows,
            "summary": summarise(rows)}  # fmt: skip


def link(
    json: JsonOpt = False,
    sweep: Annotated[
        bool,
        typer.Option("--sweep-latency", help="The largest round trip each controller and mode survives."),
    ] = False,
    controllers: Annotated[str, typer.Option("--controllers", help="Sweep: controllers.")] = "pid,st3m",
    modes: Annotated[
        str,
        typer.Option(
            "--modes",
            help="Sweep: modes (ground, ground+predictor, onboard: st3m only; recommended: each one's own).",
        ),
    ] = "ground,ground+predictor",
    rtts: Annotated[str, typer.Option("--rtt-ms", help="Sweep: round trips, ms.")] = "0,40,80,100,120",
    seeds: Annotated[int, typer.Option("--seeds", help="Sweep: seeds per flight.")] = 1,
    jitter_ms: Annotated[float, typer.Option("--jitter-ms", help="Sweep: round-trip jitter, ms.")] = 20.0,
    burst_loss: Annotated[float, typer.Option("--burst-loss", help="Sweep: burst loss share.")] = 0.05,
    corrupt: Annotated[float, typer.Option("--corrupt", help="Sweep: byte corruption probability.")] = 0.01,
    workers: Annotated[int, typer.Option("--workers", help="Sweep: flights at once.")] = 2,
    controller: Annotated[
        str, typer.Option("--controller", help="st3m (the shipped policy, or --policy), pid or track.")
    ] = "st3m",
    policy: Annotated[Path | None, typer.Option("--policy", help="ONNX policy.")] = None,
    seconds: Annotated[
        float, typer.Option("--seconds", help="Flight time to measure, s (real time).")
    ] = 20.0,
) -> None:
    """At 100 Hz real time against the sim-device: loop jitter (p50, p99) and per-tick compute.

    With --sweep-latency: for each controller and mode, the largest round trip at which the
    transition and the climb-turn still finish without a crash through a radio-like link
    (jitter, burst loss, corruption), and the tracking there against the zero-latency figure.
    """
    if sweep:
        res = sweep_latency(controllers, modes, rtts, seeds, jitter_ms, burst_loss, corrupt, workers)
        if json:
            print_json(res)
        else:
            _print_sweep(res)
        return
    res = bench_link(controller, policy, seconds)
    if json:
        print_json(res)
        return
    c = console()
    j = res["jitter_us"]
    c.print(
        f"st3m bench link: {res['controller']}, {res['ticks']} ticks at 100 Hz real time ({res['reason']})"
    )
    c.print(f"loop jitter        p50 {j['p50']:8.1f} us   p99 {j['p99']:8.1f} us   max {j['max']:8.1f} us"
            f"   (goal p99 <= {GOAL_JITTER_P99_US:.0f} us)")  # fmt: skip
    for k, v in res["compute_us"].items():
        goal = f"   (goal <= {GOAL_COMPUTE_US:.0f} us)" if k == "total" else ""
        c.print(
            f"compute {k:10s} p50 {v['p50']:8.1f} us   p99 {v['p99']:8.1f} us   max {v['max']:8.1f} us{goal}"
        )
    # CPU time of the ground station's thread over the same ticks: what the tick costs, whatever else
    # the machine runs (wall time on a shared machine adds the time others held the core)
    c.print("cpu time of the same ticks (control = estimate + policy + encode):")
    for k, v in res["cpu_us"].items():
        c.print(f"cpu     {k:10s} p50 {v['p50']:6.1f} us  p99 {v['p99']:6.1f} us  min {v['min']:6.1f} us"
                f"  max {v['max']:6.1f} us")  # fmt: skip
    la = res["load_avg"]
    if la is not None:
        c.print(f"load average {la[0]:.2f} {la[1]:.2f} {la[2]:.2f} (1, 5, 15 min) at the end")
    c.print("goals met" if res["meets_goals"] else "goals NOT met")
