"""``st3m bench link``: the ground station's loop jitter and per-tick compute at 100 Hz real time."""

from __future__ import annotations

import math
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


def link(
    json: JsonOpt = False,
    controller: Annotated[
        str, typer.Option("--controller", help="st3m (the shipped policy, or --policy), pid or track.")
    ] = "st3m",
    policy: Annotated[Path | None, typer.Option("--policy", help="ONNX policy.")] = None,
    seconds: Annotated[
        float, typer.Option("--seconds", help="Flight time to measure, s (real time).")
    ] = 20.0,
) -> None:
    """At 100 Hz real time against the sim-device: loop jitter (p50, p99) and per-tick compute."""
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
    c.print("goals met" if res["meets_goals"] else "goals NOT met")
