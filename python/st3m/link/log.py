"""The flight log of ``st3m link``: JSON lines, flushed at least every second.

One object per line, kind in ``"k"``; wall time ``"w"`` (s since the ground
station started), vehicle time ``"t_us"`` (TELEMETRY clock), sequence numbers
as on the wire:

=========  =====================================================================
k          fields
=========  =====================================================================
meta       version, controller, trajectory, port, position_source, vehicle,
           ref_duration, ref_end, policy (path, run_id) - first line
tel        every TELEMETRY frame: seq, t_us, acc, gyro, quat, lcs (last_cmd_seq), state, flags
status     every STATUS frame: seq, t_us, frames_ok, crc_errors, framing_errors,
           rejected_commands, loop_overruns, battery_mv
tick       one control tick: t (flight time, s), tel_seq, t_us, pos, vel (NED),
           vel_body, quat, omega (the estimate), target, ref, done, cmd_seq, cmd
           (throttle x3, tilt x2), state, us (decode/estimate/policy/encode compute, us)
cmd        any other frame sent: seq, type (command/arm), values, why
           (idle, resend, arm, disarm)
event      what, msg: link lost/reopened, armed, failsafe, finished, aborted, ...
end        reason, metrics, counters
=========  =====================================================================

:func:`read_log` and :func:`to_flight_log` turn a log back into the
evaluation's :class:`st3m.eval.sim.FlightLog`, so ``st3m plot`` and the
metrics are the evaluation's own.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from st3m.errors import St3mError
from st3m.eval.crash import CRASH_REASONS, crash_codes
from st3m.eval.sim import FlightLog
from st3m.sim.frames import euler_from_quat, rotmat

__all__ = ["LogWriter", "read_log", "to_flight_log", "LOG_VERSION"]

LOG_VERSION = 1
_FLUSH_S = 0.5


def _clean(x: Any) -> Any:
    """JSON has no NaN: write non-finite floats as null."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    return x


class LogWriter:
    """Appends records; flushes when the last flush is older than half a second (and on close)."""

    def __init__(self, path: str | Path | None, t0: float | None = None) -> None:
        self.path = Path(path) if path else None
        self.t0 = time.monotonic() if t0 is None else t0
        self._f: TextIO | None = None
        self._last = time.monotonic()
        self.records = 0
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            try:
                self._f = self.path.open("w", buffering=1 << 16)
            except OSError as exc:
                raise St3mError(f"cannot write the flight log {self.path}: {exc}") from exc

    def write(self, kind: str, **fields: Any) -> None:
        if self._f is None:
            return
        rec = {"k": kind, "w": round(time.monotonic() - self.t0, 6), **fields}
        try:
            line = json.dumps(rec, separators=(",", ":"), allow_nan=False)
        except ValueError:
            line = json.dumps(_clean(rec), separators=(",", ":"))
        self._f.write(line + "\n")
        self.records += 1
        now = time.monotonic()
        if now - self._last >= _FLUSH_S:
            self.flush()

    def flush(self) -> None:
        if self._f is not None:
            self._f.flush()
            self._last = time.monotonic()

    def close(self) -> None:
        if self._f is not None:
            self._f.flush()
            self._f.close()
            self._f = None


def read_log(path: str | Path) -> list[dict[str, Any]]:
    """All records of a flight log (a truncated last line, from a crash, is skipped)."""
    p = Path(path)
    if not p.is_file():
        raise St3mError(f"flight log {p} not found (write one with `st3m link --log FILE`)")
    out = []
    with p.open() as f:
        for i, line in enumerate(f):
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                if line.endswith("\n"):
                    raise St3mError(f"{p} line {i + 1} is not JSON: not an st3m link flight log?") from None
    if not out or out[0].get("k") != "meta":
        raise St3mError(f"{p} does not start with a meta record: not an st3m link flight log")
    return out


def _arr(ticks: list[dict], key: str, width: int) -> np.ndarray:
    a = np.array([[np.nan] * width if t.get(key) is None else t[key] for t in ticks], dtype=np.float64)
    return a.reshape(len(ticks), width)


def to_flight_log(records: list[dict[str, Any]], gear_height_m: float | None = None) -> FlightLog:
    """The evaluation's FlightLog (N = 1) of a link flight, from what the ground station saw.

    Positions and velocities are the position source's, attitude the
    on-board estimate, rates the gyro. A crash is what the evaluation calls
    one (inverted, non-finite, or touching the ground faster than 2 m/s
    downwards), judged on the estimate.
    """
    meta = records[0]
    ticks = [r for r in records if r.get("k") == "tick"]
    if not ticks:
        raise St3mError("the flight log has no control ticks (the vehicle was never flown)")
    t = np.array([r["t"] for r in ticks], dtype=np.float64)
    pos = _arr(ticks, "pos", 3)
    vel = _arr(ticks, "vel", 3)
    quat = _arr(ticks, "quat", 4)
    omega = _arr(ticks, "omega", 3)
    gear = float(meta.get("gear_height_m", 0.0) if gear_height_m is None else gear_height_m)
    finite = np.isfinite(quat).all(1)
    R = rotmat(np.where(finite[:, None], quat, [1.0, 0.0, 0.0, 0.0]))
    codes = np.where(finite, crash_codes(pos, vel, R[:, 2, 2], gear), 1)
    crash = int(np.argmax(codes > 0)) if (codes > 0).any() else -1
    reason = CRASH_REASONS[int(codes[crash])] if crash >= 0 else ""
    return FlightLog(
        controller=str(meta.get("controller", "")),
        trajectory=str(meta.get("trajectory", "")),
        t=t,
        pos=pos[:, None, :],
        vel=vel[:, None, :],
        euler=euler_from_quat(np.where(finite[:, None], quat, [1.0, 0.0, 0.0, 0.0]))[:, None, :],
        omega=omega[:, None, :],
        target=_arr(ticks, "target", 3)[:, None, :],
        ref=_arr(ticks, "ref", 3),
        command=_arr(ticks, "cmd", 5)[:, None, :],
        planner_done=np.array([bool(r.get("done")) for r in ticks])[:, None],
        crash_step=np.array([crash], dtype=np.int64),
        crash_reason=[reason],
        ref_duration=float(meta["ref_duration"]),
        ref_end=np.array(meta["ref_end"], dtype=np.float64),
    )
