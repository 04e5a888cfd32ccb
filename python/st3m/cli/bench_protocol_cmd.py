"""``st3m bench protocol``: throughput of the C and Python protocol decoders."""

from __future__ import annotations

from st3m.cli.common import JsonOpt, console, print_json

__all__ = ["protocol"]


def protocol(json: JsonOpt = False) -> None:
    """C parser MB/s (host build, one call over a large buffer) and Python decoder frames/s."""
    from st3m.protocol.bench import bench_protocol

    res = bench_protocol()
    if json:
        print_json(res)
        return
    c = console()
    c_mb, c_fps = res["c_mb_per_s"], res["c_frames_per_s"]
    py_mb, py_fps = res["python_mb_per_s"], res["python_frames_per_s"]
    c.print(f"C parser (host build) : {c_mb:>9,.1f} MB/s {c_fps:>11,.0f} frames/s")
    c.print(f"Python Decoder (4 KiB): {py_mb:>9,.1f} MB/s {py_fps:>11,.0f} frames/s")
    goal_c, goal_py = res["goal_c_mb_per_s"], res["goal_python_frames_per_s"]
    c.print(f"goals: C {goal_c:,.0f} MB/s, Python {goal_py:,.0f} frames/s")

