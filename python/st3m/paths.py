"""Where the project's non-Python parts live (firmware sources, protocol files, export/)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["PACKAGE_DIR", "REPO_ROOT", "FIRMWARE_DIR", "PROTOCOL_DIR", "EXPORT_DIR", "VEHICLES_DIR"]

PACKAGE_DIR = Path(__file__).resolve().parent
VEHICLES_DIR = PACKAGE_DIR / "vehicles"
# st3m is installed editable from the repository (``pip install -e .``); the C
# firmware core and the protocol vectors are read from the checkout.
REPO_ROOT = PACKAGE_DIR.parents[1]
FIRMWARE_DIR = REPO_ROOT / "firmware"
PROTOCOL_DIR = REPO_ROOT / "protocol"
EXPORT_DIR = REPO_ROOT / "export"
