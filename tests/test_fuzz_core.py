"""fuzz_core: its seed scripts, its test-only breaks, and proof that it catches each break.

The slow test builds the firmware core once per deliberately wrong rule
(``-DST3M_FUZZ_BREAK_<NAME>``) and fuzzes it from the committed seeds until
an invariant fires: each break must be caught by the invariant it breaks.
"""

from __future__ import annotations

import shutil
import struct
import subprocess

import protocol_vectors as V
import pytest
from core_seeds import Script, core_seed_files

from st3m.paths import FIRMWARE_DIR

SRC = FIRMWARE_DIR / "lib" / "st3m_core" / "src"
WARN = (
    "-std=c99 -Wall -Wextra -Werror -pedantic -Wshadow -Wstrict-prototypes -Wconversion -Wno-sign-conversion"
).split()
BREAKS = {
    "IDLE": "disarmed_idle",
    "BOUNDS": "outputs_bounded",
    "ARMING": "arming",
    "HOLD": "failsafe_timing",
    "DESCEND": "failsafe_timing",
    "COUNTERS": "counters",
    "TELEMETRY": "telemetry",
    "POLICY": "policy_fallback",
    "TOUCHDOWN": "touchdown",
}


def test_script_bytes_follow_fuzz_core_format():
    s = Script(oneshot=True, no_imu_to_arm=True, drain16=3, policy=True, start_us=0xFFFFFFF0)
    assert bytes(s.data) == bytes([0b101111]) + struct.pack("<I", 0xFFFFFFF0)
    s = Script().arm(1).command().step_us(1234).step_us(2_000_000).ticks(256, cmd_every=10).imu(4, b"")
    assert bytes(s.data[5:]) == (
        bytes([1, 1])  # ARM(1)
        + bytes([0, 0, 0, 0, 100, 100])  # COMMAND: idle throttles, tilts mid-travel
        + bytes([5])
        + struct.pack("<H", 1234)  # STEP in us
        + bytes([5 | 8])
        + struct.pack("<H", 62_500)  # STEP in 32 us units: 2 s
        + bytes([6 | 8, 255, 10])  # 256 TICKS with IMU, COMMAND every 10
        + bytes([4, 4])  # IMU frozen
    )
    assert bytes(Script().policy_output(bytes(5), obs_fails=True).data[5:]) == bytes([7 | 8 | 16]) + bytes(5)
    long_chunk = bytes(Script().link(bytes(300)).data[5:])
    assert long_chunk == bytes([2, 255]) + bytes(255) + bytes([2, 45]) + bytes(45)


def test_bad_script_parameters_are_refused():
    with pytest.raises(ValueError, match="drain16"):
        Script(drain16=8)
    with pytest.raises(ValueError, match="u32"):
        Script(start_us=2**32)


def test_every_vector_has_a_seed_and_the_seeds_are_committed():
    vec = V.load_vectors()
    seeds = core_seed_files(vec)
    names = {n.split("_", 1)[1].removesuffix(".bin") for n in seeds}
    assert {g["name"] for g in vec["good"]} <= names
    assert {st["name"] for st in vec["streams"]} <= names
    on_disk = {p.name: p.read_bytes() for p in V.CORE_SEEDS_DIR.glob("*.bin")}
    assert on_disk == seeds


def test_break_hooks_compile_cleanly_and_are_off_by_default(tmp_path):
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        pytest.skip("no C compiler")
    for name in BREAKS:
        for src in ("st3m_fw.c", "st3m_outputs.c"):
            out = str(tmp_path / "x.o")
            cmd = [cc, *WARN, f"-DST3M_FUZZ_BREAK_{name}", f"-I{SRC}", "-c", "-o", out, str(SRC / src)]
            subprocess.run(cmd, check=True)
    text = (SRC / "st3m_fw.c").read_text() + (SRC / "st3m_outputs.c").read_text()
    assert {n for n in BREAKS if f"ST3M_FUZZ_BREAK_{n}" in text} == set(BREAKS)


@pytest.mark.slow
def test_fuzz_core_catches_every_deliberate_break():
    if shutil.which("clang") is None:
        pytest.skip("clang (libFuzzer) not installed: make sysdeps")
    r = subprocess.run(
        ["make", "-s", "-C", str(FIRMWARE_DIR), "fuzz-breaks", "BREAK_SECONDS=60", "BREAK_FROM=seeds"],
        capture_output=True,
        text=True,
        timeout=900,
    )
    rows = {}
    for line in r.stdout.splitlines():
        cols = line.split()
        if cols and cols[0] in BREAKS:
            rows[cols[0]] = cols[2]
    assert rows == BREAKS, r.stdout + r.stderr
    assert r.returncode == 0, r.stdout + r.stderr
