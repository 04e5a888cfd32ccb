"""The whole flight on one figure: ``st3m plot`` of one or several flight logs, overlaid.

Ten panels, every flight in its own colour: the top view (east across, north up, with the
reference), altitude, position error, speed, roll, pitch and yaw, the link quality (STATUS frames
received per second and the device's error counters; none for an ``st3m eval --log`` flight), the
three throttle commands and the two tilt commands. The controllers command throttles and tilts
directly, so there is no attitude command to draw beside roll, pitch and yaw; the commands are the
last row. Input is the records of each log (:func:`st3m.link.log.read_log`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from st3m.flight.logexport import tick_rows

__all__ = ["flight_series", "plot_flights"]

_ERRORS = ("crc_errors", "framing_errors", "rejected_commands", "loop_overruns")


def flight_series(records: list[dict[str, Any]]) -> dict[str, np.ndarray]:
    """Arrays of a flight's ticks, keyed as :data:`st3m.flight.logexport.CSV_COLUMNS` (NaN where not
    measured), plus, from the STATUS records (empty arrays when fewer than two): ``link_t`` (s of
    flight time), ``link_rate_hz`` (frames the device received per second of its own clock ``t_us``,
    between two STATUS records) and ``link_errors`` (the sum of the error counters)."""
    rows = list(tick_rows(records))
    out = {k: np.array([np.nan if r[k] is None else r[k] for r in rows], dtype=np.float64)
           for k in rows[0] if k not in ("state",)} if rows else {}  # fmt: skip
    status = [r for r in records if r.get("k") == "status" and isinstance(r.get("frames_ok"), int | float)]
    if rows and len(status) >= 2:
        w = np.array([float(r.get("w") or 0.0) for r in status])
        ok = np.array([float(r["frames_ok"]) for r in status])
        err = np.array([sum(float(r.get(k) or 0) for k in _ERRORS) for r in status])
        us = [r.get("t_us") for r in status]  # the vehicle's clock: frames per second of flight
        on_vehicle_clock = all(isinstance(u, int | float) for u in us)
        clock = np.array(us, dtype=np.float64) * 1e-6 if on_vehicle_clock else w
        tick_clock = out["t_us"] * 1e-6 if on_vehicle_clock else out["w"]
        good = np.isfinite(tick_clock) & np.isfinite(out["t"])
        t_of = np.interp(clock, tick_clock[good], out["t"][good]) if good.sum() >= 2 else clock
        dt = np.diff(clock)
        rate = np.where(dt > 0, np.diff(ok) / np.where(dt > 0, dt, 1.0), np.nan)
        out.update(link_t=t_of[1:], link_rate_hz=rate, link_errors=err[1:])
    else:
        out.update(link_t=np.zeros(0), link_rate_hz=np.zeros(0), link_errors=np.zeros(0))
    return out


def plot_flights(flights: list[tuple[str, list[dict[str, Any]]]], path: str | Path) -> Path:
    """Write the ten-panel PNG of ``flights`` (label, records) to ``path``; returns the path. The path
    is checked by the caller (:func:`st3m.eval.plot.check_figure_path`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(5, 2, figsize=(12, 15))
    top, alt, err, spd = ax[0, 0], ax[0, 1], ax[1, 0], ax[1, 1]
    roll, pitch, yaw, link = ax[2, 0], ax[2, 1], ax[3, 0], ax[3, 1]
    thr, tilt = ax[4, 0], ax[4, 1]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    any_link = False
    for j, (label, records) in enumerate(flights):
        s = flight_series(records)
        if not s or s["t"].size == 0:
            continue
        c, t = colors[j % len(colors)], s["t"]
        if j == 0:  # the reference of the first flight (overlaid flights fly the same one)
            top.plot(s["ref_e_m"], s["ref_n_m"], "k--", lw=1.0, label="reference")
            alt.plot(t, -s["ref_d_m"], "k--", lw=1.0, label="reference")
        top.plot(s["pos_e_m"], s["pos_n_m"], color=c, label=label)
        top.plot(s["pos_e_m"][:1], s["pos_n_m"][:1], "o", color=c, ms=4)
        alt.plot(t, -s["pos_d_m"], color=c, label=label)
        err.plot(t, s["err_m"], color=c, label=label)
        spd.plot(t, np.sqrt(s["vel_n_m_s"] ** 2 + s["vel_e_m_s"] ** 2 + s["vel_d_m_s"] ** 2), color=c,
                 label=label)  # fmt: skip
        roll.plot(t, s["roll_deg"], color=c, label=label)
        pitch.plot(t, s["pitch_deg"], color=c, label=label)
        yaw.plot(t, s["yaw_deg"], color=c, label=label)
        for k, ls in zip((1, 2, 3), ("-", "--", ":"), strict=True):
            thr.plot(t, s[f"throttle_{k}"], color=c, ls=ls, label=f"{label} motor {k}")
        for k, ls in zip((1, 2), ("-", "--"), strict=True):
            tilt.plot(t, np.degrees(s[f"tilt_{k}_rad"]), color=c, ls=ls, label=f"{label} tilt {k}")
        if s["link_t"].size:
            any_link = True
            link.plot(s["link_t"], s["link_rate_hz"], color=c, label=f"{label} frames ok/s")
            link.plot(s["link_t"], s["link_errors"], color=c, ls=":", label=f"{label} errors (total)")
    if not any_link:
        link.text(0.5, 0.5, "no link records\n(a simulated flight: st3m eval --log)", ha="center",
                  va="center", transform=link.transAxes)  # fmt: skip
    top.set_xlabel("east (m)")
    top.set_ylabel("north (m)")
    top.set_title("top view")
    top.set_aspect("equal", adjustable="datalim")
    for a, lab in ((alt, "altitude -z (m)"), (err, "position error (m)"), (spd, "speed (m/s)"),
                   (roll, "roll (deg)"), (pitch, "pitch (deg)"), (yaw, "yaw (deg)"),
                   (link, "link: STATUS frames/s, errors"), (thr, "throttle command (0..1)"),
                   (tilt, "tilt command (deg)")):  # fmt: skip
        a.set_ylabel(lab)
        a.set_xlabel("time (s)")
    for a in ax.flat:
        a.grid(alpha=0.3)
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=7, loc="best")
    fig.tight_layout()
    p = Path(path)
    fig.savefig(p, dpi=90)
    plt.close(fig)
    return p
