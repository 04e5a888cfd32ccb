"""Shared CLI helpers: option types and output (tables via rich, --json via stdout)."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

__all__ = ["VehicleOpt", "PolicyOpt", "JsonOpt", "print_json", "console"]

VehicleOpt = Annotated[
    Path | None,
    typer.Option("--vehicle", help="Vehicle TOML file (default: the paper's airframe).", show_default=False),
]
PolicyOpt = Annotated[
    Path | None,
    typer.Option(
        "--policy",
        help="ONNX policy (default: the one shipped with st3m, st3m/data/policy.onnx).",
        show_default=False,
    ),
]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print machine-readable JSON instead of a table.")]


def print_json(data: Any) -> None:
    json.dump(data, sys.stdout, indent=2, sort_keys=True, default=float)
    sys.stdout.write("\n")


def console():
    from rich.console import Console

    return Console()
