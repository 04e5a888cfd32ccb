"""``st3m bench onboard``: the on-board mode against the ground mode through the sim-device.

Each run is one ``st3m link`` flight (:func:`st3m.link.session.fly_sim`: a
sim-device child process at ``--speed max``, the ground station in this
process) of the ST3M controller: the ground mode at ``--ground-latency-ms``
(default 0) and the on-board mode at each ``--latency-ms`` (one way: the
round trip is twice it), for each trajectory and seed (the sim-device's
``--seed``: its IMU noise and sensor draws). Printed per run: how the flight
ended, the crash (if any), and the tracking figures of ``st3m eval``
(``pos_err_mean_m``, ``pos_err_max_m``: the distance from the reference,
measured from the position source's samples on the ground); then, per
trajectory and mode, the mean over seeds and the ratio of the on-board
mean error to the ground mode's.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path
from typing import Annotated, Any

import typer

from st3m.cli.common import JsonOpt, console, print_json

__all__ = ["bench_onboard", "onboard"]


def _one(mode: str, trajectory: str, latency_ms: float, seed: int, workdir: Path) -> dict[str, Any]:
    from st3m.control.factory import make_controller
    from st3m.link.loop import LinkConfig
    from st3m.link.session import fly_sim
    from st3m.planning.trajectories import load_trajectory
    from st3m.sim.params import load_vehicle

    veh = load_vehicle()
    ctrl = make_controller("st3m", veh)
    traj = load_trajectory(trajectory)
    tag = f"{mode}-{trajectory}-{latency_ms:g}ms-s{seed}"
    cfg = LinkConfig(port="", status=False, mode=mode)
    res, _ = fly_sim(ctrl, traj, veh, workdir, seed=seed, link=cfg, tag=tag,
                     device_args=["--latency-ms", f"{latency_ms:g}"])  # fmt: skip
    m = res.metrics or {}
    return {
        "mode": mode,
        "trajectory": trajectory,
        "latency_ms": latency_ms,
        "round_trip_ms": 2 * latency_ms,
        "seed": seed,
        "reason": res.reason,
        "crashed": bool(res.crash) or bool(m.get("crashed", False)),
        "crash": res.crash or "",
        "pos_err_mean_m": m.get("pos_err_mean_m", math.nan),
        "pos_err_max_m": m.get("pos_err_max_m", math.nan),
        "time_to_finish_s": m.get("time_to_finish_s", math.nan),
    }


def bench_onboard(
    trajectories: list[str], latencies_ms: list[float], seeds: int, ground_latency_ms: float = 0.0
) -> dict[str, Any]:
    """Every run (see the module docstring) and the per-(trajectory, mode, latency) summary."""
    from st3m.errors import St3mError

    if seeds < 1:
        raise St3mError(f"--seeds must be >= 1, got {seeds}")
    for lat in [*latencies_ms, ground_latency_ms]:
        if not (math.isfinite(lat) and 0 <= lat <= 2000):
            raise St3mError(f"latencies are one-way milliseconds in 0..2000, got {lat}")
    runs = []
    with tempfile.TemporaryDirectory() as d:
        for traj in trajectories:
            for seed in range(seeds):
                runs.append(_one("ground", traj, ground_latency_ms, seed, Path(d)))
                for lat in latencies_ms:
                    runs.append(_one("onboard", traj, lat, seed, Path(d)))
    summary = []
    for traj in trajectories:
        ground = [r for r in runs if r["trajectory"] == traj and r["mode"] == "ground"]
        g_mean = _mean([r["pos_err_mean_m"] for r in ground])
        groups = [("ground", ground_latency_ms, ground)] + [
            (
                "onboard",
                lat,
                [
                    r
                    for r in runs
                    if r["trajectory"] == traj and r["mode"] == "onboard" and r["latency_ms"] == lat
                ],
            )  # fmt: skip
            for lat in latencies_ms
        ]
        for mode, lat, rs in groups:
            mean = _mean([r["pos_err_mean_m"] for r in rs])
            summary.append({
                "trajectory": traj, "mode": mode, "round_trip_ms": 2 * lat, "runs": len(rs),
                "crashes": sum(r["crashed"] for r in rs),
                "finished": sum(r["reason"] == "finished" for r in rs),
                "pos_err_mean_m": mean,
                "pos_err_max_m": max((r["pos_err_max_m"] for r in rs), default=math.nan),
                "vs_ground_mean": mean / g_mean if g_mean > 0 else math.nan,
            })  # fmt: skip
    return {"runs": runs, "summary": summary}


def _mean(xs: list[float]) -> float:
    ok = [x for x in xs if math.isfinite(x)]
    return sum(ok) / len(ok) if ok else math.nan


def onboard(
    json: JsonOpt = False,
    trajectory: Annotated[
        list[str] | None,
        typer.Option("--trajectory", help="Trajectories (repeat); default transition, climb-turn."),
    ] = None,
    latency_ms: Annotated[
        list[float] | None,
        typer.Option("--latency-ms", help="On-board runs at this one-way latency, ms (repeat); default 150."),
    ] = None,
    ground_latency_ms: Annotated[
        float, typer.Option("--ground-latency-ms", help="One-way latency of the ground-mode runs, ms.")
    ] = 0.0,
    seeds: Annotated[int, typer.Option("--seeds", help="Sim-device seeds 0..N-1 per configuration.")] = 1,
) -> None:
    """On-board vs ground mode (ST3M) through the sim-device: crashes and tracking error per round trip."""
    res = bench_onboard(
        trajectory or ["transition", "climb-turn"], latency_ms or [150.0], seeds, ground_latency_ms
    )
    if json:
        print_json(res)
        return
    c = console()
    for r in res["runs"]:
        crash = "CRASH " + r["crash"] if r["crashed"] else "no crash"
        c.print(f"{r['trajectory']:12s} {r['mode']:8s} round trip {r['round_trip_ms']:6.0f} ms  "
                f"seed {r['seed']}  {r['reason']:16s} {crash:18s} "
                f"pos err mean {r['pos_err_mean_m']:6.3f} m  max {r['pos_err_max_m']:6.3f} m")  # fmt: skip
    c.print("[bold]summary (mean over seeds)[/bold]")
    for s in res["summary"]:
        c.print(f"{s['trajectory']:12s} {s['mode']:8s} round trip {s['round_trip_ms']:6.0f} ms  "
                f"{s['finished']}/{s['runs']} finished, {s['crashes']} crashed  pos err mean "
                f"{s['pos_err_mean_m']:6.3f} m ({s['vs_ground_mean']:.2f}x ground)  "
                f"max {s['pos_err_max_m']:6.3f} m")  # fmt: skip
