"""The cost of authenticated frames: host verification time, a Cortex-M7 estimate, the wire budget.

* Host: the firmware core's receive path (``st3m_fw_rx_port``: parse, verify,
  apply) over a buffer of authenticated COMMAND frames in one ctypes call,
  best of a few runs of process CPU time, per frame; the same for v1 frames to a device without a
  key; the difference is what authentication adds (the goal: <= 2 us).
* Cortex-M7: SHA-256 compressions per frame (the key's inner and outer states
  are precomputed: ceil((m + 9) / 64) + 1 for m signed bytes) times the
  dynamic instruction count of one ``st3m_sha256_compress``, counted from its
  arm-none-eabi-gcc -O2 -mcpu=cortex-m7 disassembly (each loop body times its
  trip count: 16 message loads, 48 schedule steps, 8 passes of 8 rounds), at one cycle per
  instruction: the Teensy 4 runs code from ITCM and keeps the stack in DTCM
  with no wait states, and this ALU chain is mostly serial, so the M7's dual
  issue buys little. Without the toolchain the last recorded count is used.
* The wire: authenticated COMMAND at 100 Hz up, authenticated TELEMETRY at
  100 Hz plus STATUS at 1 Hz down, against 70 % of 115200 baud 8N1.
"""

from __future__ import annotations

import math
import re
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

from st3m.errors import St3mError
from st3m.paths import FIRMWARE_DIR
from st3m.protocol.codec import AUTH_TRAILER_LEN, HEADER_LEN, PAYLOAD_LEN, TAG_LEN, Auth, encode, frame_len
from st3m.protocol.messages import Command, MessageType

__all__ = [
    "M7_HZ",
    "LINE_BYTES_PER_S",
    "compressions_per_frame",
    "m7_compress_instructions",
    "wire_budget",
    "bench_auth",
]

M7_HZ = 600e6
"""Teensy 4.0 core clock, Hz."""
LINE_BYTES_PER_S = 115200 / 10
"""115200 baud 8N1: 10 bits a byte."""
BUDGET_SHARE = 0.70
_RECORDED_COMPRESS_INSTRUCTIONS = 2356
"""Dynamic instructions of st3m_sha256_compress (arm-none-eabi-gcc 13, -O2, M7), for hosts without it."""
_LOOP_TRIPS = (16, 48, 8)  # message loads, schedule steps, 8 rounds per pass (st3m_sha256.c)
_ARM_FLAGS = ["-std=c99", "-mcpu=cortex-m7", "-mfpu=fpv5-d16", "-mfloat-abi=hard", "-mthumb", "-O2",
              "-ffunction-sections"]  # fmt: skip
_KEY = bytes(range(32))


def compressions_per_frame(msg_type: int) -> int:
    """SHA-256 compressions to sign or verify one authenticated frame of ``msg_type``."""
    signed = HEADER_LEN + PAYLOAD_LEN[msg_type] + AUTH_TRAILER_LEN - TAG_LEN
    return math.ceil((signed + 9) / 64) + 1  # inner (after the key block) + outer (32-byte digest: 1)


def m7_compress_instructions() -> tuple[int, str]:
    """(dynamic instruction count of one SHA-256 compression on the M7, where the figure came from)."""
    gcc, objdump = shutil.which("arm-none-eabi-gcc"), shutil.which("arm-none-eabi-objdump")
    src = FIRMWARE_DIR / "lib" / "st3m_core" / "src" / "st3m_sha256.c"
    if gcc is None or objdump is None or not src.is_file():
        return _RECORDED_COMPRESS_INSTRUCTIONS, "recorded (no arm-none-eabi toolchain here)"
    with tempfile.TemporaryDirectory() as d:
        obj = Path(d) / "sha.o"
        subprocess.run([gcc, *_ARM_FLAGS, "-c", str(src), "-o", str(obj)], check=True, capture_output=True)
        dis = subprocess.run(
            [objdump, "-d", "--section=.text.st3m_sha256_compress", str(obj)],
            check=True,
            capture_output=True,
            text=True,
        ).stdout
    addrs: list[int] = []
    loops: list[tuple[int, int]] = []
    for line in dis.splitlines():
        m = re.match(r"\s+([0-9a-f]+):\s+(?:[0-9a-f]{4}\s?)+\s+(\S+)\s*(\S*)", line)
        if not m:
            continue
        a = int(m.group(1), 16)
        addrs.append(a)
        t = re.match(r"([0-9a-f]+)$", m.group(3) or "")
        if m.group(2).startswith("b") and t and int(t.group(1), 16) < a:
            loops.append((int(t.group(1), 16), a))
    if len(loops) != len(_LOOP_TRIPS):
        return _RECORDED_COMPRESS_INSTRUCTIONS, f"recorded (found {len(loops)} loops, expected 3)"
    total = len(addrs)
    for (lo, hi), trips in zip(loops, _LOOP_TRIPS, strict=True):
        body = sum(lo <= a <= hi for a in addrs)
        total += body * (trips - 1)
    return total, "counted from arm-none-eabi-gcc -O2 -mcpu=cortex-m7"


def wire_budget() -> dict[str, float]:
    """Shares of 115200 baud 8N1 each way, authenticated.

    Up: COMMAND at 100 Hz; down: TELEMETRY at 100 Hz and STATUS at 1 Hz.
    """
    up = 100 * frame_len(MessageType.COMMAND, auth=True)
    down = 100 * frame_len(MessageType.TELEMETRY, auth=True) + frame_len(MessageType.STATUS, auth=True)
    return {
        "up_bytes_per_s": up,
        "down_bytes_per_s": down,
        "up_share": up / LINE_BYTES_PER_S,
        "down_share": down / LINE_BYTES_PER_S,
        "limit_share": BUDGET_SHARE,
    }


def _commands(n: int, key: bytes | None, session: int) -> bytes:
    out = []
    for i in range(n):
        cmd = Command((0.0, 0.0, 0.0), (0.0, 0.0))
        out.append(encode(cmd, i & 0xFFFF, None if key is None else Auth(key, session, i + 1)))
    return b"".join(out)


def _rx_seconds(data: bytes, key: bytes | None, session: int, n: int, repeat: int) -> float:
    from st3m.firmware.core import FirmwareCore

    best = math.inf
    for _ in range(repeat):
        core = FirmwareCore(now_us=0)
        core.auth_begin(session, key)
        t0 = time.process_time()  # CPU time: the figure stays the code's on a shared, loaded machine
        core.feed(data, 1000)
        best = min(best, time.process_time() - t0)
        if core.counters().commands_ok != n:
            raise St3mError("the core did not apply every benchmark COMMAND: the build is broken")
    return best


def bench_auth(n_frames: int = 20_000, repeat: int = 3) -> dict:
    """Measure and estimate; returns a dict of figures (times in us, cycles at 600 MHz)."""
    session = 0x5E5510A7
    t_auth = _rx_seconds(_commands(n_frames, _KEY, session), _KEY, session, n_frames, repeat)
    t_v1 = _rx_seconds(_commands(n_frames, None, session), None, session, n_frames, repeat)
    instr, source = m7_compress_instructions()
    per_type = {}
    for t in (MessageType.COMMAND, MessageType.ARM, MessageType.TELEMETRY, MessageType.STATUS):
        c = compressions_per_frame(t)
        per_type[t.name] = {"compressions": c, "m7_cycles": c * instr, "m7_us": c * instr / M7_HZ * 1e6}
    m7_per_s = 100 * (per_type["COMMAND"]["m7_cycles"] + per_type["TELEMETRY"]["m7_cycles"])
    return {
        "frames": n_frames,
        "host_rx_auth_us_per_frame": t_auth / n_frames * 1e6,
        "host_rx_v1_us_per_frame": t_v1 / n_frames * 1e6,
        "host_auth_added_us_per_frame": (t_auth - t_v1) / n_frames * 1e6,
        "goal_host_verify_us": 2.0,
        "m7_compress_instructions": instr,
        "m7_compress_source": source,
        "m7": per_type,
        "m7_load_at_100hz": m7_per_s / M7_HZ,
        "wire": wire_budget(),
    }
