"""Build and load the firmware core for the host (``libst3m_core.so``).

The same C sources the Teensy runs (``firmware/lib/st3m_core/src``) are built
with the host compiler by ``make -C firmware host-lib`` and loaded with
:mod:`ctypes`. Tests, the differential protocol test and the sim-device all go
through :func:`load_core`, so there is one host build.
"""

from __future__ import annotations

import ctypes
import fcntl
import shutil
import subprocess
import threading

from st3m.errors import St3mError
from st3m.paths import FIRMWARE_DIR

__all__ = ["load_core", "core_library_path"]

_lock = threading.Lock()
_libs: dict[bool, ctypes.CDLL] = {}


def core_library_path(policy: bool = False):
    """The host library; with ``policy`` the build with ``ST3M_WITH_POLICY`` and the shipped policy."""
    return FIRMWARE_DIR / "build" / "host" / ("libst3m_core_policy.so" if policy else "libst3m_core.so")


def load_core(policy: bool = False) -> ctypes.CDLL:
    """Build (if sources changed) and load the host firmware core, once per process.

    ``policy``: the core built with ``ST3M_WITH_POLICY`` around the shipped exported policy
    (``python/st3m/data/st3m_policy.h``), as the Teensy's policy build: what the sim-device's
    on-board mode flies. A separate library, so both can be loaded in one process.
    """
    with _lock:
        if policy in _libs:
            return _libs[policy]
        if not (FIRMWARE_DIR / "Makefile").is_file():
            raise St3mError(f"firmware sources not found at {FIRMWARE_DIR}; install st3m from a checkout")
        if shutil.which("make") is None or shutil.which("cc") is None:
            raise St3mError("building the firmware core needs `make` and a C compiler (`cc`) on PATH")
        target = "host-lib-policy" if policy else "host-lib"
        # one build at a time across processes (pytest and its sim-device children start together)
        lock_path = FIRMWARE_DIR / "build" / "host" / ".build.lock"
        lock_path.parent.mkdir(parents=True, exist_ok=True)
        with lock_path.open("w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            cmd = ["make", "-s", "-C", str(FIRMWARE_DIR), target]
            res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            raise St3mError(f"building the firmware core failed:\n{res.stdout}{res.stderr}")
        lib = ctypes.CDLL(str(core_library_path(policy)))
        _libs[policy] = lib
        return lib
