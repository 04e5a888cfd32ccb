"""The firmware core's C flags, read from their one source, ``firmware/flags.mk``.

The Makefile includes that file; the exporter compiles the policy header with
the same flags (:data:`st3m.export.c_header.HOST_FLAGS`), since the header is
compiled inside the core; ``platformio.ini``'s native build repeats them.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

from st3m.errors import St3mError
from st3m.paths import FIRMWARE_DIR

__all__ = ["FLAGS_FILE", "core_cflags"]

FLAGS_FILE = FIRMWARE_DIR / "flags.mk"
_LINE = re.compile(r"^ST3M_CFLAGS\s*:=\s*(.+)$", re.MULTILINE)


def core_cflags(path: str | Path = FLAGS_FILE) -> tuple[str, ...]:
    """The flags of ``ST3M_CFLAGS := ...`` in ``path`` (default ``firmware/flags.mk``), in order."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise St3mError(f"cannot read the firmware's C flags {p}: {exc.strerror or exc}") from None
    m = _LINE.search(text)
    if m is None:
        raise St3mError(f"{p}: no 'ST3M_CFLAGS := ...' line; it holds the firmware core's C flags")
    flags = tuple(shlex.split(m.group(1)))
    if not flags:
        raise St3mError(f"{p}: ST3M_CFLAGS is empty")
    return flags
