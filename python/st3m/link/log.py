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
           (throttle x3, tilt x2), state, phase (fly, hold, land; watch and disarm
           ticks have cmd and target null: observed, not commanded),
           us (estimate/policy/encode compute, us)
nav        each second with ``--attitude aided``: t_us and the navigation filter's accuracy
           (st3m.link.navstate.NavAccuracy: pos_h_m, pos_v_m, vel_m_s, tilt_deg, source_h_m,
           source_v_m, source_vel_m_s, fused, rejected, since_fix_s; 1-sigma)
cmd        any other frame sent: seq, type (command/arm), values, why
           (idle, resend, arm, disarm)
link       every 100 TELEMETRY frames: t_us, rtt_ms (median round trip, vehicle clock),
           rtt_jitter_ms (its std), rtt_max_ms, rtt_samples, unacked (share of commands
           never acknowledged), down_loss (share of TELEMETRY missing); st3m.link.rtt
event      what, msg: link lost/reopened, armed, failsafe, finished, controller_failed, ...;
           an internal_error event also holds the traceback
end        reason, error (the message of an error exit, else null), phase, metrics,
           touchdown_m_s (hardest ground contact, m/s down), touchdowns, crash
           (the first crash's reason, "" none), counters, stats, link (as the link
           record) - last line,
           written on every exit
=========  =====================================================================

:func:`read_log` and :func:`to_flight_log` turn a log back into the
evaluation's :class:`st3m.eval.sim.FlightLog`, so ``st3m plot`` and the
metrics are the evaluation's own. A damaged record (bytes that are not UTF-8,
a line that is not a JSON object, a tick without a numeric ``t`` or with an
array of the wrong length) is skipped and counted in a :class:`LogDamage`, so
one bad line does not cost the flight; only a log with no usable meta record
or no usable tick is refused.
"""

from __future__ import annotations

import contextlib
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from st3m.errors import St3mError
from st3m.flight.crash import CRASH_REASONS, crash_codes
from st3m.flight.log import FlightLog
from st3m.sim.frames import euler_from_quat, rotmat

__all__ = ["LogWriter", "LogDamage", "read_log", "to_flight_log", "LOG_VERSION"]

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
    """Appends records; flushes when the last flush is older than half a second (and on close).

    A write that fails (disk full, file size limit, the medium gone) stops the
    logging, not the flight: the error is passed once to ``on_error`` (a
    message naming the file), :attr:`failed` keeps it, and later records are
    dropped. What was written before stays a readable log.
    """

    def __init__(
        self, path: str | Path | None, t0: float | None = None, on_error: Callable[[str], None] | None = None
    ) -> None:
        self.path = Path(path) if path else None
        self.t0 = time.monotonic() if t0 is None else t0
        self.on_error = on_error
        self.failed: str | None = None
        self._f: TextIO | None = None
        self._last = time.monotonic()
        self.records = 0
        if self.path is not None:
            try:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self._f = self.path.open("w", buffering=1 << 16)
            except OSError as exc:
                raise St3mError(
                    f"cannot write the flight log {self.path}: {exc}; choose another --log path"
                ) from exc

    def write(self, kind: str, **fields: Any) -> None:
        if self._f is None:
            return
        rec = {"k": kind, "w": round(time.monotonic() - self.t0, 6), **fields}
        try:
            line = json.dumps(rec, separators=(",", ":"), allow_nan=False)
        except ValueError:
            line = json.dumps(_clean(rec), separators=(",", ":"))
        try:
            self._f.write(line + "\n")
        except OSError as exc:
            self._fail(exc)
            return
        self.records += 1
        now = time.monotonic()
        if now - self._last >= _FLUSH_S:
            self.flush()

    def flush(self) -> None:
        if self._f is not None:
            try:
                self._f.flush()
            except OSError as exc:
                self._fail(exc)
                return
            self._last = time.monotonic()

    def close(self) -> None:
        if self._f is not None:
            try:
                self._f.flush()
            except OSError as exc:
                self._fail(exc)
                return
            self._f.close()
            self._f = None

    def _fail(self, exc: OSError) -> None:
        f, self._f = self._f, None
        with contextlib.suppress(OSError):
            f.close()  # its buffer cannot be written either: losing it is the point
        self.failed = f"cannot write the flight log {self.path} any more ({exc}); logging stopped"
        if self.on_error is not None:
            self.on_error(self.failed)


@dataclass
class LogDamage:
    """Damaged records skipped while reading a flight log: how many, and the first one's line."""

    count: int = 0
    first_line: int | None = None  # 1-based; None when only records without a line were skipped

    def add(self, line: int | None) -> None:
        self.count += 1
        if line is not None and (self.first_line is None or line < self.first_line):
            self.first_line = line

    def __str__(self) -> str:
        where = "" if self.first_line is None else f", the first at line {self.first_line}"
        return f"skipped {self.count} damaged record(s){where}"


# the arrays a tick carries (key, length); each may be null (not measured)
_TICK_ARRAYS = (("pos", 3), ("vel", 3), ("quat", 4), ("omega", 3), ("target", 3), ("ref", 3), ("cmd", 5))


def _number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _tick_ok(r: dict[str, Any]) -> bool:
    """A tick the plot can use: a finite number ``t`` and each array null or of its length."""
    t = r.get("t")
    if not _number(t) or not math.isfinite(t):
        return False
    for key, width in _TICK_ARRAYS:
        v = r.get(key)
        if v is None:
            continue
        if not isinstance(v, list) or len(v) != width or not all(x is None or _number(x) for x in v):
            return False
    return True


def read_log(path: str | Path, damage: LogDamage | None = None) -> list[dict[str, Any]]:
    """The usable records of a flight log.

    A truncated last line (from a crash) is dropped silently; any other damaged
    record (not UTF-8, not a JSON object, a tick :func:`to_flight_log` could not
    use) is dropped and counted in ``damage``. Raises :class:`St3mError` if the
    first usable record is not the meta record.
    """
    p = Path(path)
    if not p.is_file():
        raise St3mError(f"flight log {p} not found (write one with `st3m link --log FILE`)")
    damage = LogDamage() if damage is None else damage
    out = []
    try:
        with p.open("rb") as f:
            for i, raw in enumerate(f, start=1):
                try:
                    rec = json.loads(raw.decode("utf-8"))
                except (UnicodeDecodeError, json.JSONDecodeError):
                    if raw.endswith(b"\n") and raw.strip():
                        damage.add(i)
                    continue  # a truncated last line is the crash's, not damage
                if not isinstance(rec, dict) or (rec.get("k") == "tick" and not _tick_ok(rec)):
                    damage.add(i)
                    continue
                out.append(rec)
    except OSError as exc:
        raise St3mError(f"cannot read the flight log {p}: {exc.strerror or exc}") from None
    if not out or out[0].get("k") != "meta":
        extra = f" ({damage})" if damage.count else ""
        raise St3mError(f"{p} does not start with a meta record{extra}: not an st3m link flight log")
    return out


def _arr(ticks: list[dict], key: str, width: int) -> np.ndarray:
    a = np.array([[np.nan] * width if t.get(key) is None else t[key] for t in ticks], dtype=np.float64)
    return a.reshape(len(ticks), width)


def _meta_reference(meta: dict[str, Any]) -> tuple[float, np.ndarray]:
    d, end = meta.get("ref_duration"), meta.get("ref_end")
    ok = _number(d) and math.isfinite(d) and isinstance(end, list) and len(end) == 3
    ok = ok and all(_number(x) and math.isfinite(x) for x in end)
    if not ok:
        raise St3mError(
            f"the flight log's meta record has no usable ref_duration / ref_end ({d!r}, {end!r}): the "
            "metrics need the reference it flew; the log is damaged or not written by `st3m link`"
        )
    return float(d), np.array(end, dtype=np.float64)


def to_flight_log(
    records: list[dict[str, Any]], gear_height_m: float | None = None, damage: LogDamage | None = None
) -> FlightLog:
    """The evaluation's FlightLog (N = 1) of a link flight, from what the ground station saw.

    Positions and velocities are the position source's, attitude the
    on-board estimate, rates the gyro. A crash is what the evaluation calls
    one (inverted, non-finite, or touching the ground faster than 2 m/s
    downwards), judged on the estimate. Ticks it cannot use are skipped and
    counted in ``damage``; no usable tick at all is a :class:`St3mError`.
    """
    meta = records[0]
    ref_duration, ref_end = _meta_reference(meta)
    ticks = []
    for r in records:
        if r.get("k") != "tick":
            continue
        if _tick_ok(r):
            ticks.append(r)
        elif damage is not None:
            damage.add(None)
    if not ticks:
        extra = f"; {damage}" if damage is not None and damage.count else ""
        raise St3mError(f"the flight log has no usable control ticks (the vehicle was never flown{extra})")
    t = np.array([r["t"] for r in ticks], dtype=np.float64)
    pos = _arr(ticks, "pos", 3)
    vel = _arr(ticks, "vel", 3)
    quat = _arr(ticks, "quat", 4)
    omega = _arr(ticks, "omega", 3)
    g = meta.get("gear_height_m") if gear_height_m is None else gear_height_m
    gear = float(g) if _number(g) and math.isfinite(g) else 0.0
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
        ref_duration=ref_duration,
        ref_end=ref_end,
    )
