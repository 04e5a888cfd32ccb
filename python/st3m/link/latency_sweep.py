"""How much round trip each controller and mode survives: flights through the sim-device's radio.

For every controller, mode and round trip of a grid (ascending), every
trajectory is flown once per seed through a sim-device whose link looks like
a radio (:mod:`st3m.simdevice.radio`): each direction gets a base latency of
``(rtt - jitter) / 2``, an exponential jitter of mean ``jitter / 2`` (so the
mean round trip, excluding the 10 ms telemetry period, is ``rtt`` and the
jitter adds ``jitter`` on average), bursty loss and byte corruption. The
largest round trip a controller and mode holds is the last grid point before
the first one where any flight crashed or did not finish. The reference is
the same flights over a clean, zero-latency link.

A :class:`Mode` names how the loop is closed: ``ground`` (the ground station
computes the commands from the delayed telemetry), ``ground+predictor`` (the
same, with :mod:`st3m.link.predictor`), ``onboard`` (the exported policy flies
on the vehicle from NAV_UPLINKs, :mod:`st3m.link.onboard`; only controllers
with an on-board version, the others are skipped for it).
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from st3m.errors import St3mError

__all__ = [
    "Radio",
    "Mode",
    "MODES",
    "RECOMMENDED_MODES",
    "parse_modes",
    "resolve_mode",
    "fly_one",
    "sweep",
    "summarise",
]


@dataclass(frozen=True)
class Radio:
    """The link of one condition: round trip, jitter (ms), loss and corruption (per direction)."""

    rtt_ms: float = 0.0
    jitter_ms: float = 20.0
    burst_loss: float = 0.05  # mean share of frames lost in bursts
    burst_len: float = 4.0  # frames
    corrupt: float = 0.01  # per byte

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rtt_ms) and self.rtt_ms >= 0):
            raise St3mError(f"round trip must be >= 0 ms, got {self.rtt_ms}")
        if not (math.isfinite(self.jitter_ms) and self.jitter_ms >= 0):
            raise St3mError(f"--jitter-ms must be >= 0, got {self.jitter_ms}")

    @property
    def clean(self) -> bool:
        return self.rtt_ms == 0 and self.jitter_ms == 0 and self.burst_loss == 0 and self.corrupt == 0

    def device_args(self) -> list[str]:
        """The sim-device options of this link (module docstring)."""
        jit = min(self.jitter_ms, self.rtt_ms)  # the jitter cannot make the mean round trip negative
        args = ["--latency-ms", f"{(self.rtt_ms - jit) / 2:g}", "--jitter-ms", f"{jit / 2:g}"]
        if self.burst_loss > 0:
            args += ["--burst-loss", f"{self.burst_loss:g}", "--burst-len", f"{self.burst_len:g}"]
        if self.corrupt > 0:
            args += ["--corrupt", f"{self.corrupt:g}"]
        return args


@dataclass(frozen=True)
class Mode:
    """How the loop is closed (module docstring)."""

    name: str
    predict: bool = False
    link_mode: str = "ground"  # LinkConfig.mode: "ground" (COMMANDs) or "onboard" (NAV_UPLINKs)


MODES = {
    "ground": Mode("ground"),
    "ground+predictor": Mode("ground+predictor", predict=True),
    "onboard": Mode("onboard", link_mode="onboard"),
}


ONBOARD_CONTROLLERS = ("st3m", "pid", "track")
"""Controllers with an on-board version (:func:`st3m.link.onboard.check_mode`); the sweep's sim-device
flies the one named (``--onboard-controller``)."""

RECOMMENDED_MODES = {"st3m": "onboard", "pid": "onboard", "track": "onboard"}
"""Each controller's recommended mode through a radio: on board (its loop no longer runs through the
link; README, "Which mode")."""

RECOMMENDED = "recommended"  # the --modes name resolved per controller through RECOMMENDED_MODES


def parse_modes(text: str) -> list[Mode]:
    """``"ground,ground+predictor"`` -> modes; an unknown one is refused with the known ones.

    ``recommended`` stands for each controller's own (:func:`resolve_mode`).
    """
    known = [*MODES, RECOMMENDED]
    out = []
    for name in (s.strip() for s in text.split(",") if s.strip()):
        if name not in known:
            raise St3mError(f"unknown mode {name!r}: choose from {', '.join(known)}")
        out.append(MODES[name] if name in MODES else Mode(RECOMMENDED))
    if not out:
        raise St3mError(f"no mode given: choose from {', '.join(known)}")
    return out


def resolve_mode(mode: Mode, controller: str) -> Mode:
    """``recommended`` -> the controller's recommended mode (:data:`RECOMMENDED_MODES`); others as given."""
    return MODES[RECOMMENDED_MODES[controller]] if mode.name == RECOMMENDED else mode


def fly_one(controller: str, mode: str, trajectory: str, radio: Radio, seed: int) -> dict[str, Any]:
    """One flight through the sim-device -> its record (finished, crash, tracking, measured link)."""
    from st3m.control.factory import make_controller
    from st3m.link.loop import LinkConfig
    from st3m.link.prearm import PrearmLimits
    from st3m.link.session import fly_sim
    from st3m.planning.trajectories import load_trajectory
    from st3m.sim.params import load_vehicle

    m = MODES[mode]
    veh = load_vehicle()
    ctrl = make_controller(controller, veh)
    traj = load_trajectory(trajectory)
    cfg = LinkConfig(port="", status=False, predict=m.predict, mode=m.link_mode,
                     prearm=PrearmLimits(check_latency=False))  # fmt: skip
    args = [] if radio.clean else radio.device_args()
    with tempfile.TemporaryDirectory() as d:
        res, dev = fly_sim(ctrl, traj, veh, Path(d), seed=seed, device_args=args, link=cfg, tag="sweep")
    met = res.metrics or {}
    return {
        "controller": controller,
        "mode": mode,
        "trajectory": trajectory,
        "seed": seed,
        "radio": asdict(radio),
        "reason": res.reason,
        "crash": res.crash or "",
        "ok": res.reason == "finished" and not res.crash,
        "pos_err_mean_m": met.get("pos_err_mean_m"),
        "pos_err_max_m": met.get("pos_err_max_m"),
        "link": res.link,
        # lockstep time-outs: the ground station did not answer within 0.5 s wall (a loaded machine),
        # so the device ran on at real time and the link's delay grew beyond the impairments'
        "lockstep_timeouts": (dev or {}).get("lockstep_timeouts"),
    }


def flight_line(f: dict[str, Any]) -> str:
    """One flight's record as one line: what a slow sweep prints as each flight lands."""
    link = f.get("link") or {}
    mean, mx, rtt = f.get("pos_err_mean_m"), f.get("pos_err_max_m"), link.get("rtt_ms")
    figs = "" if mean is None else f", mean {mean:.2f} max {mx:.2f} m"
    lag = f.get("lockstep_timeouts")
    return (
        f"{f['controller']} {f['mode']} {f['trajectory']} seed {f['seed']} rtt {f['radio']['rtt_ms']:g} ms: "
        f"{'ok' if f['ok'] else 'FAILED ' + (f['crash'] or f['reason'])}{figs}"
        + ("" if rtt is None else f" (measured rtt {rtt:.0f} ms)")
        + (f" [{lag} lockstep time-outs: the machine lagged]" if lag else "")
    )


def _run(
    jobs: list[tuple], workers: int, progress: Callable[[str], None] | None = None
) -> list[dict[str, Any]]:
    out = []
    if workers <= 1:
        for j in jobs:
            out.append(fly_one(*j))
            if progress:
                progress(flight_line(out[-1]))
        return out
    with ProcessPoolExecutor(max_workers=workers) as ex:
        for f in ex.map(fly_one, *zip(*jobs, strict=True)):
            out.append(f)
            if progress:
                progress(flight_line(f))
    return out


def _mean(xs: list[float | None]) -> float:
    v = [x for x in xs if x is not None]
    return float(sum(v) / len(v)) if v else math.nan


def _cell(flights: list[dict[str, Any]]) -> dict[str, Any]:
    """One (controller, mode, round trip): did every flight finish without a crash, and its tracking."""
    by_traj: dict[str, dict[str, float]] = {}
    for t in sorted({f["trajectory"] for f in flights}):
        fs = [f for f in flights if f["trajectory"] == t]
        by_traj[t] = {
            "pos_err_mean_m": _mean([f["pos_err_mean_m"] for f in fs]),
            "pos_err_max_m": max((f["pos_err_max_m"] or math.nan) for f in fs),
            "rtt_measured_ms": _mean([(f["link"] or {}).get("rtt_ms") for f in fs]),
        }
    return {
        "ok": all(f["ok"] for f in flights),
        "failed": [
            f"{f['trajectory']} seed {f['seed']}: {f['crash'] or f['reason']}" for f in flights if not f["ok"]
        ],
        "trajectories": by_traj,
        # each flight's record: its lockstep time-outs tell a loaded machine from a radio
        "flights": flights,
    }


def sweep(
    controllers: list[str],
    modes: list[Mode],
    trajectories: list[str],
    rtts_ms: list[float],
    seeds: list[int],
    radio: Radio,
    workers: int = 1,
    progress: Callable[[str], None] | None = None,
) -> list[dict[str, Any]]:
    """Per controller and mode: the reference (clean link) and each round trip, ascending, until the
    first failing one -> rows of :func:`summarise`'s input."""
    rows = []
    for c in controllers:
        for m in (resolve_mode(m, c) for m in modes):
            if m.link_mode == "onboard" and c not in ONBOARD_CONTROLLERS:
                if progress:
                    progress(f"{c} {m.name}: skipped (no on-board version)")
                continue
            ref_jobs = [
                (c, m.name, t, Radio(0, 0, 0, radio.burst_len, 0), s) for t in trajectories for s in seeds
            ]
            ref = _cell(_run(ref_jobs, workers, progress))
            cells = []
            for r in sorted(rtts_ms):
                rad = Radio(r, radio.jitter_ms, radio.burst_loss, radio.burst_len, radio.corrupt)
                cell = _cell(
                    _run([(c, m.name, t, rad, s) for t in trajectories for s in seeds], workers, progress)
                )
                cell["rtt_ms"] = r
                cells.append(cell)
                if progress:
                    verdict = "ok" if cell["ok"] else "FAILED " + "; ".join(cell["failed"])
                    progress(f"{c} {m.name} rtt {r:g} ms: {verdict}")
                if not cell["ok"]:
                    break
            rows.append({"controller": c, "mode": m.name, "recommended": RECOMMENDED_MODES.get(c) == m.name,
                         "reference": ref, "cells": cells})  # fmt: skip
    return rows


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per controller and mode: the largest round trip held, its tracking and the ratio to the reference."""
    out = []
    for row in rows:
        held = [c for c in row["cells"] if c["ok"]]
        best = held[-1] if held else None
        ref = row["reference"]["trajectories"]
        res = {
            "controller": row["controller"],
            "mode": row["mode"],
            "recommended": row.get("recommended", False),
            "max_rtt_ms": best["rtt_ms"] if best else None,
            "first_failure": next(
                ({"rtt_ms": c["rtt_ms"], "why": c["failed"]} for c in row["cells"] if not c["ok"]), None
            ),
            "reference_ok": row["reference"]["ok"],
            "trajectories": {},
        }
        for t, rf in ref.items():
            at = best["trajectories"].get(t) if best else None
            res["trajectories"][t] = {
                "ref_pos_err_mean_m": rf["pos_err_mean_m"],
                "pos_err_mean_m": at["pos_err_mean_m"] if at else None,
                "pos_err_max_m": at["pos_err_max_m"] if at else None,
                "rtt_measured_ms": at["rtt_measured_ms"] if at else None,
                "ratio": (at["pos_err_mean_m"] / rf["pos_err_mean_m"])
                if at and rf["pos_err_mean_m"]
                else None,
            }
        out.append(res)
    return out
