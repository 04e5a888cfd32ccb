"""``st3m bench protocol``: decoder throughput and the cost of authenticated frames."""

from __future__ import annotations

from st3m.cli.common import JsonOpt, console, print_json

__all__ = ["protocol"]


def protocol(json: JsonOpt = False) -> None:
    """Decoder speeds; the cost of authentication: host us/frame, Cortex-M7 cycles, the wire budget."""
    from st3m.firmware.auth_bench import bench_auth
    from st3m.protocol.bench import bench_protocol

    res = bench_protocol()
    res["auth"] = bench_auth()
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
    a = res["auth"]
    c.print("authenticated frames (SPEC.md section 8):")
    c.print(
        f"  host, core receive path per COMMAND: {a['host_rx_auth_us_per_frame']:.2f} us authenticated, "
        f"{a['host_rx_v1_us_per_frame']:.2f} us v1: verification adds "
        f"{a['host_auth_added_us_per_frame']:.2f} us (goal <= {a['goal_host_verify_us']:.0f} us)"
    )
    c.print(
        f"  Cortex-M7 @ 600 MHz: {a['m7_compress_instructions']} instructions per SHA-256 compression "
        f"({a['m7_compress_source']}), ~1 cycle each"
    )
    for name, m in a["m7"].items():
        cyc, us = m["m7_cycles"], m["m7_us"]
        c.print(f"    {name:<9} {m['compressions']} compressions ~ {cyc:>6,} cycles = {us:.1f} us")
    c.print(f"    COMMAND + TELEMETRY at 100 Hz: {100 * a['m7_load_at_100hz']:.2f} % of the M7")
    w = a["wire"]
    c.print(
        f"  wire at 115200 8N1: up {w['up_bytes_per_s']:.0f} B/s = {100 * w['up_share']:.1f} %, "
        f"down {w['down_bytes_per_s']:.0f} B/s = {100 * w['down_share']:.1f} % "
        f"(limit {100 * w['limit_share']:.0f} % each way)"
    )
