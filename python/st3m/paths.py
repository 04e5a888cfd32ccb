"""Where the project's non-Python parts live (firmware sources, protocol files, export/), and the check
that an output file can be written before work that would be lost."""

from __future__ import annotations

import os
from pathlib import Path

from st3m.errors import St3mError

__all__ = ["PACKAGE_DIR", "REPO_ROOT", "FIRMWARE_DIR", "PROTOCOL_DIR", "EXPORT_DIR", "VEHICLES_DIR",
           "check_output_path"]  # fmt: skip

PACKAGE_DIR = Path(__file__).resolve().parent
VEHICLES_DIR = PACKAGE_DIR / "vehicles"
# st3m is installed editable from the repository (``pip install -e .``); the C
# firmware core and the protocol vectors are read from the checkout.
REPO_ROOT = PACKAGE_DIR.parents[1]
FIRMWARE_DIR = REPO_ROOT / "firmware"
PROTOCOL_DIR = REPO_ROOT / "protocol"
EXPORT_DIR = REPO_ROOT / "export"


def check_output_path(path: str | Path, what: str, example: str = "out.png") -> Path:
    """Make sure ``path`` can be written before any work is done: create its folder, or refuse.

    ``what`` names the file in the messages (``"plot"``, ``"gains file"``), ``example`` the file name
    suggested when ``path`` is a folder. Raises :class:`St3mError` when ``path`` is a folder, its
    folder cannot be created, or either is not writable. Nothing is written to ``path`` itself.
    """
    p = Path(path)
    if p.is_dir():
        raise St3mError(f"the {what} {p} is a folder; give a file name in it, such as {p / example}")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise St3mError(
            f"cannot create the folder {p.parent} for the {what} {p}: {exc.strerror or exc}; "
            "choose another path"
        ) from None
    if not os.access(p.parent, os.W_OK | os.X_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise St3mError(f"cannot write the {what} {p}: permission denied; choose another path")
    return p
