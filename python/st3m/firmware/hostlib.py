"""Build and load the firmware core for the host (``libst3m_core.so``).

The same C sources the Teensy runs (``firmware/lib/st3m_core/src``) are built
with the host compiler by ``make -C firmware host-lib`` and loaded with
:mod:`ctypes`. Tests, the differential protocol test and the sim-device all go
through :func:`load_core`, so there is one host build.
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
import threading

from st3m.errors import St3mError
from st3m.paths import FIRMWARE_DIR

__all__ = ["load_core", "core_library_path"]

_lock = threading.Lock()
_lib: ctypes.CDLL | None = None


def core_library_path():
    return FIRMWARE_DIR / "build" / "host" / "libst3m_core.so"


def load_core() -> ctypes.CDLL:
    """Build (if sources changed) and load the host firmware core, once per process."""
    global _lib
    with _lock:
        if _lib is not None:
            return _lib
        if not (FIRMWARE_DIR / "Makefile").is_file():
            raise St3mError(f"firmware sources not found at {FIRMWARE_DIR}; install st3m from a checkout")
        if shutil.which("make") is None or shutil.which("cc") is None:
            raise St3mError("building the firmware core needs `make` and a C compiler (`cc`) on PATH")
        res = subprocess.run(
            ["make", "-s", "-C", str(FIRMWARE_DIR), "host-lib"], capture_output=True, text=True
        )
        if res.returncode != 0:
            raise St3mError(f"building the firmware core failed:\n{res.stdout}{res.stderr}")
        _lib = ctypes.CDLL(str(core_library_path()))
        return _lib
