"""Speed of the protocol decoders (a benchmark that prints figures, not a timed test).

* C: ``st3m_parse_buffer`` of the host build over one large buffer in a single
  ctypes call (so the figure is the parser's, not ctypes'), best of a few runs.
* Python: :class:`~st3m.protocol.Decoder` fed 4 KiB chunks, as a serial port
  reader would.

The traffic is what the link carries: COMMAND and TELEMETRY frames, one each
per 10 ms, in equal numbers. Goals (issue 5): C >= 100 MB/s, Python >=
50,000 frames/s. ``st3m bench protocol [--json]`` prints these.
"""

from __future__ import annotations

import time

from st3m.errors import St3mError
from st3m.protocol.codec import Decoder, encode
from st3m.protocol.messages import Command, Telemetry

__all__ = ["bench_protocol", "traffic"]


def traffic(n_pairs: int) -> bytes:
    """``n_pairs`` x (COMMAND + TELEMETRY) frames with varying fields (90 bytes a pair)."""
    pairs = []
    for i in range(256):
        x = i / 256.0
        cmd = Command((0.5 + 0.1 * x, 0.5, 0.55 - 0.1 * x), (0.3 * x, -0.3 * x))
        accel, gyro = (0.1 * x, -0.2, -9.81 + x), (0.01, -0.02 * x, 0.003)
        tlm = Telemetry(i * 10_000, accel, gyro, (1.0, 0.0, 0.01 * x, 0.0), i, 1, 0)
        pairs.append(encode(cmd, i) + encode(tlm, i))
    reps, rest = divmod(n_pairs, len(pairs))
    return b"".join(pairs) * reps + b"".join(pairs[:rest])


def _best(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def bench_protocol(c_megabytes: float = 32.0, py_frames: int = 200_000, repeat: int = 3) -> dict:
    """Measure both decoders; returns a dict of figures (MB = 10^6 bytes)."""
    from st3m.protocol.c_codec import CParser

    c_data = traffic(int(c_megabytes * 1e6 / 90))
    c_frames = 2 * (len(c_data) // 90)
    parser = CParser()

    def run_c() -> None:
        if parser.count(c_data) != c_frames:
            raise St3mError("C parser dropped frames of the benchmark traffic: the core build is broken")

    c_s = _best(run_c, repeat)

    py_data = traffic(py_frames // 2)
    chunks = [py_data[i : i + 4096] for i in range(0, len(py_data), 4096)]

    def run_py() -> None:
        dec = Decoder()
        n = 0
        for c in chunks:
            n += len(dec.feed(c))
        if n != py_frames:
            raise St3mError(f"Python decoder returned {n} of {py_frames} frames")

    py_s = _best(run_py, repeat)
    return {
        "c_bytes": len(c_data),
        "c_seconds": c_s,
        "c_mb_per_s": len(c_data) / c_s / 1e6,
        "c_frames_per_s": c_frames / c_s,
        "python_frames": py_frames,
        "python_seconds": py_s,
        "python_frames_per_s": py_frames / py_s,
        "python_mb_per_s": len(py_data) / py_s / 1e6,
        "goal_c_mb_per_s": 100.0,
        "goal_python_frames_per_s": 50_000.0,
    }
