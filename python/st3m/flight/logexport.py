"""Flight logs for other tools: CSV for pandas, MCAP with Foxglove's schemas, and eval flights as logs.

The input is the records of a flight log (JSON lines, the schema of :mod:`st3m.link.log` and
``docs/flight-log.md``), as :func:`st3m.link.log.read_log` returns them: a ``meta`` record, then
``tick``, ``status``, ``event``, ``cmd``, ``tel`` records and a closing ``end``. Every record's
``w`` (s since the flight's start) is its time in both exports.

* :func:`write_csv`: one row per control tick, the columns of :data:`CSV_COLUMNS` (NED metres,
  m/s, degrees for the attitude, rad/s, command fractions and radians), the link counters of the
  latest ``status`` record carried forward.
* :func:`write_mcap`: an MCAP file, JSON messages with JSON-Schema schemas. The 3D panel's channels
  use Foxglove's well-known schema names (``foxglove.FrameTransform`` on ``/tf``,
  ``foxglove.PoseInFrame`` on ``/pose`` and ``/target``, ``foxglove.PosesInFrame`` on
  ``/reference`` and ``/flown``, ``foxglove.Log`` on ``/events``); the plottable channels
  (``/state``, ``/command``, ``/link``) are plain JSON objects with schemas ``st3m.*``. See
  :data:`CHANNELS`. Frames: ``world`` (x north, y west, z up, what the 3D panel shows upright) is
  the parent of ``ned`` (the project's earth frame, rotated 180 deg about north), itself the parent
  of ``body`` (FRD).
* :func:`flight_records`: one vehicle of an evaluation's ``FlightLog`` as the same records, so
  ``st3m eval --log`` writes what ``st3m plot`` and ``st3m log export`` read.

Pure functions over records; the only I/O is writing the one output file.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from st3m.errors import St3mError

__all__ = ["CSV_COLUMNS", "CHANNELS", "LINK_COUNTERS", "tick_rows", "write_csv", "write_mcap",
           "mcap_messages", "flight_records", "write_jsonl"]  # fmt: skip

LOG_VERSION = 1  # the flight-log schema version these functions read and write
LINK_COUNTERS = ("frames_ok", "crc_errors", "framing_errors", "rejected_commands", "loop_overruns",
                 "battery_mv")  # fmt: skip
_XYZ = ("n", "e", "d")
_COMMAND_KEYS = ("throttle_1", "throttle_2", "throttle_3", "tilt_1_rad", "tilt_2_rad")
CSV_COLUMNS = (
    ("w", "t", "t_us", "tel_seq", "cmd_seq", "state", "done")
    + tuple(f"pos_{a}_m" for a in _XYZ)
    + tuple(f"vel_{a}_m_s" for a in _XYZ)
    + ("qw", "qx", "qy", "qz", "roll_deg", "pitch_deg", "yaw_deg", "p_rad_s", "q_rad_s", "r_rad_s")
    + tuple(f"target_{a}_m" for a in _XYZ)
    + tuple(f"ref_{a}_m" for a in _XYZ)
    + ("err_m", *_COMMAND_KEYS)
    + LINK_COUNTERS
)
# NED -> world: 180 deg about north, so up is +z in the 3D panel (quaternion x, y, z, w)
_NED_IN_WORLD = {"x": 1.0, "y": 0.0, "z": 0.0, "w": 0.0}


# --------------------------------------------------------------------------- reading ticks
def _vec(r: dict[str, Any], key: str, n: int) -> list[float]:
    v = r.get(key)
    if not isinstance(v, list) or len(v) != n:
        return [math.nan] * n
    return [math.nan if x is None else float(x) for x in v]


def _euler_deg(q: list[float]) -> list[float]:
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return [math.degrees(a) for a in (roll, pitch, yaw)]


def tick_rows(records: Iterable[dict[str, Any]]) -> Iterator[dict[str, Any]]:
    """One dict per ``tick`` record with the keys of :data:`CSV_COLUMNS` (NaN where not measured);
    the link counters are those of the latest ``status`` record before it (None before the first)."""
    link: dict[str, Any] = dict.fromkeys(LINK_COUNTERS)
    for r in records:
        kind = r.get("k")
        if kind == "status":
            link = {c: r.get(c) for c in LINK_COUNTERS}
            continue
        if kind != "tick":
            continue
        pos, vel, q = _vec(r, "pos", 3), _vec(r, "vel", 3), _vec(r, "quat", 4)
        omega, tgt, ref, cmd = _vec(r, "omega", 3), _vec(r, "target", 3), _vec(r, "ref", 3), _vec(r, "cmd", 5)
        eul = _euler_deg(q) if all(math.isfinite(x) for x in q) else [math.nan] * 3
        err = math.dist(pos, ref) if all(map(math.isfinite, pos + ref)) else math.nan
        row = {"w": r.get("w"), "t": r.get("t"), "t_us": r.get("t_us"), "tel_seq": r.get("tel_seq"),
               "cmd_seq": r.get("cmd_seq"), "state": r.get("state"), "done": r.get("done")}  # fmt: skip
        vals = pos + vel + q + eul + omega + tgt + ref + [err] + cmd
        row.update(zip(CSV_COLUMNS[7 : 7 + len(vals)], vals, strict=True))
        row.update(link)
        yield row


def write_csv(records: Iterable[dict[str, Any]], path: str | Path) -> int:
    """Write the ticks as CSV (header :data:`CSV_COLUMNS`, empty cells where not measured); returns
    the number of rows."""
    n = 0
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(CSV_COLUMNS)
        for row in tick_rows(records):
            w.writerow(["" if _missing(row[c]) else _cell(row[c]) for c in CSV_COLUMNS])
            n += 1
    return n


def _missing(x: Any) -> bool:
    return x is None or (isinstance(x, float) and not math.isfinite(x))


def _cell(x: Any) -> Any:
    if isinstance(x, bool):
        return int(x)
    if isinstance(x, float):
        return f"{x:.9g}"
    return x


# --------------------------------------------------------------------------- JSON schemas
def _time(desc: str) -> dict[str, Any]:
    return {"type": "object", "title": "time", "description": desc,
            "properties": {"sec": {"type": "integer", "minimum": 0},
                           "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}}  # fmt: skip


def _obj(title: str, desc: str, fields: dict[str, Any]) -> dict[str, Any]:
    return {"title": title, "description": desc, "type": "object", "properties": fields}


def _nums(names: Iterable[str]) -> dict[str, Any]:
    return {n: {"type": "number"} for n in names}


_VECTOR3 = _obj("foxglove.Vector3", "A vector in 3D space", _nums("xyz"))
_QUATERNION = _obj("foxglove.Quaternion", "A quaternion (x, y, z, w)", _nums("xyzw"))
_POSE = _obj("foxglove.Pose", "A position and orientation",
             {"position": _VECTOR3, "orientation": _QUATERNION})  # fmt: skip

SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.FrameTransform": _obj(
        "foxglove.FrameTransform",
        "A transform between two reference frames in 3D space",
        {
            "timestamp": _time("Timestamp of transform"),
            "parent_frame_id": {"type": "string"},
            "child_frame_id": {"type": "string"},
            "translation": _VECTOR3,
            "rotation": _QUATERNION,
        },
    ),
    "foxglove.PoseInFrame": _obj(
        "foxglove.PoseInFrame",
        "A timestamped pose for an object or reference frame in 3D space",
        {"timestamp": _time("Timestamp of pose"), "frame_id": {"type": "string"}, "pose": _POSE},
    ),
    "foxglove.PosesInFrame": _obj(
        "foxglove.PosesInFrame",
        "An array of timestamped poses for an object or reference frame in 3D space",
        {
            "timestamp": _time("Timestamp of pose"),
            "frame_id": {"type": "string"},
            "poses": {"type": "array", "items": _POSE},
        },
    ),
    "foxglove.Log": _obj(
        "foxglove.Log",
        "A log message",
        {
            "timestamp": _time("Timestamp of log message"),
            "level": {
                "oneOf": [
                    {"title": t, "const": i}
                    for i, t in enumerate(("UNKNOWN", "DEBUG", "INFO", "WARNING", "ERROR", "FATAL"))
                ]
            },
            "message": {"type": "string"},
            "name": {"type": "string"},
            "file": {"type": "string"},
            "line": {"type": "integer", "minimum": 0},
        },
    ),
    "st3m.State": _obj(
        "st3m.State",
        "The vehicle's estimate at a control tick (NED m, m/s; deg; rad/s)",
        {
            "t": {"type": "number"},
            "altitude_m": {"type": "number"},
            "err_m": {"type": "number"},
            **{k: _obj("", "", _nums(_XYZ)) for k in ("pos_m", "vel_m_s", "target_m", "ref_m")},
            "euler_deg": _obj("", "roll, pitch, yaw", _nums(("roll", "pitch", "yaw"))),
            "omega_rad_s": _obj("", "body rates", _nums("pqr")),
        },
    ),
    "st3m.Command": _obj(
        "st3m.Command",
        "The actuator command of a control tick (fractions 0..1; rad and deg)",
        {
            "cmd_seq": {"type": "integer"},
            **_nums(
                (
                    "throttle_1",
                    "throttle_2",
                    "throttle_3",
                    "tilt_1_rad",
                    "tilt_2_rad",
                    "tilt_1_deg",
                    "tilt_2_deg",
                )
            ),
        },
    ),
    "st3m.LinkStatus": _obj(
        "st3m.LinkStatus",
        "The device's STATUS counters (cumulative) and battery",
        {**_nums(LINK_COUNTERS), "frames_ok_per_s": {"type": "number", "description": "per s of t_us"}},
    ),
}
# topic -> schema name (what a Foxglove panel looks for)
CHANNELS = {"/tf": "foxglove.FrameTransform", "/pose": "foxglove.PoseInFrame",
            "/target": "foxglove.PoseInFrame", "/reference": "foxglove.PosesInFrame",
            "/flown": "foxglove.PosesInFrame", "/events": "foxglove.Log", "/state": "st3m.State",
            "/command": "st3m.Command", "/link": "st3m.LinkStatus"}  # fmt: skip


# --------------------------------------------------------------------------- MCAP messages
def _stamp(w: float) -> dict[str, int]:
    ns = max(0, int(round(w * 1e9)))
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _v3(v: list[float]) -> dict[str, float]:
    return {"x": v[0], "y": v[1], "z": v[2]}


def _q(q: list[float]) -> dict[str, float]:  # (w, x, y, z) -> Foxglove's (x, y, z, w)
    return {"x": q[1], "y": q[2], "z": q[3], "w": q[0]}


def _pose(p: list[float], q: list[float] | None = None) -> dict[str, Any]:
    return {"position": _v3(p), "orientation": _q(q) if q is not None else _q([1.0, 0.0, 0.0, 0.0])}


def _finite(*vs: list[float]) -> bool:
    return all(math.isfinite(x) for v in vs for x in v)


_LEVELS = {"failsafe": 3, "link_lost": 3, "controller_failed": 4, "internal_error": 4}


def _path(w: float, points: list[list[float]]) -> dict[str, Any]:
    return {"timestamp": _stamp(w), "frame_id": "ned", "poses": [_pose(p) for p in points]}


def mcap_messages(
    records: list[dict[str, Any]], max_path_poses: int = 2000
) -> Iterator[tuple[str, float, dict[str, Any]]]:
    """``(topic, w seconds, message)`` for every MCAP message of a flight, in time order per topic."""
    ticks = [r for r in records if r.get("k") == "tick"]
    w0 = float(records[0].get("w") or 0.0) if records else 0.0
    yield "/tf", w0, {"timestamp": _stamp(w0), "parent_frame_id": "world", "child_frame_id": "ned",
                      "translation": _v3([0.0, 0.0, 0.0]), "rotation": _NED_IN_WORLD}  # fmt: skip
    step = max(1, math.ceil(len(ticks) / max_path_poses))
    refs = [_vec(r, "ref", 3) for r in ticks[::step]]
    refs = [p for p in refs if _finite(p)]
    if refs:
        yield "/reference", w0, _path(w0, refs)
    last_ok: float | None = None
    last_w: float | None = None
    for r in records:
        kind, w = r.get("k"), float(r.get("w") or 0.0)
        if kind == "tick":
            pos, q, tgt = _vec(r, "pos", 3), _vec(r, "quat", 4), _vec(r, "target", 3)
            row = next(tick_rows([r]))
            if _finite(pos, q):
                yield "/tf", w, {"timestamp": _stamp(w), "parent_frame_id": "ned", "child_frame_id": "body",
                                 "translation": _v3(pos), "rotation": _q(q)}  # fmt: skip
                yield "/pose", w, {"timestamp": _stamp(w), "frame_id": "ned", "pose": _pose(pos, q)}
            if _finite(tgt):
                yield "/target", w, {"timestamp": _stamp(w), "frame_id": "ned", "pose": _pose(tgt)}
            yield "/state", w, _present(_state(row))
            if _finite([row[k] for k in _COMMAND_KEYS]):
                cmd = {k: row[k] for k in _COMMAND_KEYS}
                cmd.update({f"tilt_{j}_deg": math.degrees(row[f"tilt_{j}_rad"]) for j in (1, 2)})
                yield "/command", w, _present({"cmd_seq": r.get("cmd_seq"), **cmd})
        elif kind == "status":
            msg = {c: r.get(c) for c in LINK_COUNTERS if isinstance(r.get(c), int | float)}
            ok, us = r.get("frames_ok"), r.get("t_us")
            clock = us * 1e-6 if isinstance(us, int | float) else w  # the vehicle's clock when known
            if isinstance(ok, int | float) and last_ok is not None and last_w is not None and clock > last_w:
                msg["frames_ok_per_s"] = (ok - last_ok) / (clock - last_w)
            if isinstance(ok, int | float):
                last_ok, last_w = float(ok), clock
            yield "/link", w, msg
        elif kind in ("event", "end"):
            what = str(r.get("what") or r.get("reason") or kind)
            text = str(r.get("msg") or r.get("error") or "")
            level = 4 if kind == "end" and r.get("error") else _LEVELS.get(what, 2)
            message = f"{what}: {text}" if text else what
            yield "/events", w, {"timestamp": _stamp(w), "level": level, "name": what, "message": message,
                                 "file": "", "line": 0}  # fmt: skip
    flown = [_vec(r, "pos", 3) for r in ticks[::step]]
    flown = [p for p in flown if _finite(p)]
    if flown:
        w_end = float(ticks[-1].get("w") or 0.0)
        yield "/flown", w_end, _path(w_end, flown)


def _present(d: dict[str, Any]) -> dict[str, Any]:
    """The message without its missing values (None), recursively: a plotted field is absent, not null."""
    out = {}
    for k, v in d.items():
        v = _present(v) if isinstance(v, dict) else v
        if v is not None and v != {}:
            out[k] = v
    return out


def _json_num(x: Any) -> Any:
    return None if isinstance(x, float) and not math.isfinite(x) else x


def _state(row: dict[str, Any]) -> dict[str, Any]:
    def v(prefix: str, suffix: str) -> dict[str, Any]:
        return {a: _json_num(row[f"{prefix}_{a}_{suffix}"]) for a in _XYZ}

    return {"t": _json_num(row["t"]), "pos_m": v("pos", "m"), "vel_m_s": v("vel", "m_s"),
            "target_m": v("target", "m"), "ref_m": v("ref", "m"),
            "altitude_m": _json_num(-row["pos_d_m"]), "err_m": _json_num(row["err_m"]),
            "euler_deg": {k: _json_num(row[f"{k}_deg"]) for k in ("roll", "pitch", "yaw")},
            "omega_rad_s": {k: _json_num(row[f"{k}_rad_s"]) for k in "pqr"}}  # fmt: skip


def write_mcap(records: list[dict[str, Any]], path: str | Path) -> dict[str, int]:
    """Write the flight as MCAP (JSON messages, JSON-Schema schemas, zstd chunks); returns the message
    count per topic. The meta record goes into an MCAP metadata record named ``st3m.meta``."""
    try:
        from mcap.well_known import MessageEncoding, SchemaEncoding
        from mcap.writer import Writer
    except ImportError:
        raise St3mError("MCAP export needs the mcap package: pip install 'st3m[logs]'") from None
    counts: dict[str, int] = {}
    with open(path, "wb") as f:
        wr = Writer(f)
        wr.start(profile="", library="st3m")
        schema_ids: dict[str, int] = {}
        chans: dict[str, int] = {}

        def channel(topic: str) -> int:  # registered with its first message: no empty channels
            if topic not in chans:
                name = CHANNELS[topic]
                if name not in schema_ids:
                    schema_ids[name] = wr.register_schema(name, SchemaEncoding.JSONSchema,
                                                          json.dumps(SCHEMAS[name]).encode())  # fmt: skip
                chans[topic] = wr.register_channel(topic, MessageEncoding.JSON, schema_ids[name])
            return chans[topic]

        if records and records[0].get("k") == "meta":
            wr.add_metadata("st3m.meta", {k: v if isinstance(v, str) else json.dumps(v)
                                          for k, v in records[0].items()})  # fmt: skip
        for topic, w, msg in mcap_messages(records):
            ns = max(0, int(round(w * 1e9)))
            wr.add_message(channel(topic), log_time=ns, publish_time=ns, sequence=counts.get(topic, 0),
                           data=json.dumps(msg, allow_nan=False).encode())  # fmt: skip
            counts[topic] = counts.get(topic, 0) + 1
        wr.finish()
    return counts


# --------------------------------------------------------------------------- eval flights as logs
def flight_records(log: Any, i: int, extra_meta: dict[str, Any] | None = None,
                   metrics: dict[str, Any] | None = None) -> Iterator[dict[str, Any]]:  # fmt: skip
    """Vehicle ``i`` of an evaluation's ``FlightLog`` as flight-log records: ``meta`` (with
    ``extra_meta``), one ``tick`` per step until the crash (positions, NED velocity, attitude, rates,
    target, reference and command; no telemetry or link fields) and ``end`` (``metrics``). ``w`` is
    the flight time."""
    from st3m.sim.frames import quat_from_euler

    yield {"k": "meta", "w": 0.0, "version": LOG_VERSION, "source": "st3m eval",
           "controller": log.controller, "trajectory": log.trajectory, "seed_index": i,
           "ref_duration": float(log.ref_duration), "ref_end": [float(x) for x in log.ref_end],
           **(extra_meta or {})}  # fmt: skip
    c = int(log.crash_step[i])
    end = log.t.size if c < 0 else c + 1
    e = log.euler[:end, i]
    quat = quat_from_euler(e[:, 0], e[:, 1], e[:, 2])
    for k in range(end):
        yield {"k": "tick", "w": float(log.t[k]), "t": float(log.t[k]),
               "pos": log.pos[k, i].tolist(), "vel": log.vel[k, i].tolist(), "quat": quat[k].tolist(),
               "omega": log.omega[k, i].tolist(), "target": log.target[k, i].tolist(),
               "ref": log.ref[k].tolist(), "done": bool(log.planner_done[k, i]),
               "cmd": log.command[k, i].tolist()}  # fmt: skip
    reason = f"crashed: {log.crash_reason[i]}" if c >= 0 else "finished"
    yield {"k": "end", "w": float(log.t[end - 1]), "reason": reason, "error": None, "metrics": metrics}


def write_jsonl(records: Iterable[dict[str, Any]], path: str | Path) -> int:
    """Write records as JSON lines (non-finite numbers as null); returns how many."""
    n = 0
    with open(path, "w") as f:
        for r in records:
            f.write(json.dumps(_clean(r), separators=(",", ":"), allow_nan=False) + "\n")
            n += 1
    return n


def _clean(x: Any) -> Any:
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, np.generic):
        return _clean(x.item())
    return x
