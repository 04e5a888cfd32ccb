"""Where the project's non-Python parts live (firmware sources, protocol files, the shipped policy), and
the check that an output file can be written before work that would be lost."""

from __future__ import annotations

import os
from pathlib import Path

from st3m.errors import St3mError

__all__ = ["PACKAGE_DIR", "REPO_ROOT", "FIRMWARE_DIR", "PROTOCOL_DIR", "POLICY_DIR", "SHIPPED_POLICY",
           "SHIPPED_TRACK_POLICY", "VEHICLES_DIR", "check_output_path", "check_output_dir"]  # fmt: skip

PACKAGE_DIR = Path(__file__).resolve().parent
VEHICLES_DIR = PACKAGE_DIR / "vehicles"
# The shipped policy (policy.onnx, st3m_policy.h, the run's config) is package data, so a
# `pip install st3m` flies it; defaults never point into the checkout an install was made from.
POLICY_DIR = PACKAGE_DIR / "data"
SHIPPED_POLICY = POLICY_DIR / "policy.onnx"
# the tracking policy (--controller track, observation v2) and its run's config, beside it
SHIPPED_TRACK_POLICY = POLICY_DIR / "track_policy.onnx"
# The C firmware core and the protocol vectors are read from the checkout (the firmware
# build, the sim-device's host library and the tests need the repository).
REPO_ROOT = PACKAGE_DIR.parents[1]
FIRMWARE_DIR = REPO_ROOT / "firmware"
PROTOCOL_DIR = REPO_ROOT / "protocol"


def check_output_path(
    path: str | Path, what: str, example: str = "out.png", overwrite: bool = True, force_flag: str = "--force"
) -> Path:
    """Make sure ``path`` can be written before any work is done: create its folder, or refuse.

    ``what`` names the file in the messages (``"plot"``, ``"gains file"``), ``example`` the file name
    suggested when ``path`` is a folder. Raises :class:`St3mError` when ``path`` is a folder, its
    folder cannot be created, or either is not writable, and, unless ``overwrite``, when ``path``
    exists (the message names ``force_flag``, the option that allows replacing it). Nothing is
    written to ``path`` itself.
    """
    p = Path(path)
    if p.is_dir():
        raise St3mError(f"the {what} {p} is a folder; give a file name in it, such as {p / example}")
    if not overwrite and p.exists():
        raise St3mError(
            f"the {what} {p} already exists; pass {force_flag} to replace it, or choose another path"
        )
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise St3mError(
            f"cannot create the folder {p.parent} for the {what} {p}: {_why(exc, p.parent)}; "
            "choose another path"
        ) from None
    if not os.access(p.parent, os.W_OK | os.X_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise St3mError(f"cannot write the {what} {p}: permission denied; choose another path")
    return p


def _why(exc: OSError, folder: Path) -> str:
    """Why ``folder`` could not be created: an ancestor that is a file, or the system's reason."""
    base = folder
    while not base.exists() and base != base.parent:
        base = base.parent
    if base.exists() and not base.is_dir():
        return f"{base} is a file, not a folder"
    return str(exc.strerror or exc)


def check_output_dir(path: str | Path, what: str, create: bool = True) -> Path:
    """Make sure the folder ``path`` can receive output files before any work is done.

    With ``create`` the folder is made (with its parents); without, nothing is created and the
    nearest existing ancestor must be a writable folder (so a refused command leaves no empty
    folder behind). Raises :class:`St3mError` when ``path`` or an ancestor is a file, or the
    folder cannot be created or written. ``what`` names the folder in the messages (``"run folder"``).
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise St3mError(f"the {what} {p} is a file, not a folder; choose another path")
    if create:
        try:
            p.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise St3mError(f"cannot create the {what} {p}: {_why(exc, p)}; choose another path") from None
        base = p
    else:
        base = p
        while not base.exists() and base != base.parent:
            base = base.parent
        if not base.is_dir():
            raise St3mError(
                f"cannot create the {what} {p}: {base} is a file, not a folder; choose another path"
            )
    if not os.access(base, os.W_OK | os.X_OK):
        raise St3mError(f"cannot write the {what} {p}: permission denied in {base}; choose another path")
    return p
