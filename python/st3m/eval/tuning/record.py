"""Tuning records: a tuner's results as a TOML data file, with the provenance that produced them.

Every tuner writes its results here rather than into a docstring, in the
shape of ``control/pid_gains.toml``: a ``[provenance]`` table (the command,
the commit it ran at, the UTC date, the vehicle file and its SHA-256, the
settings) beside the data. The committed records live in ``docs/tuning/``;
``docs/tuning.md`` says what each one chose and why.
"""

from __future__ import annotations

import datetime
import shlex
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

from st3m.errors import St3mError
from st3m.paths import REPO_ROOT, check_output_path
from st3m.sim.params import VehicleParams

__all__ = [
    "RECORDS_DIR",
    "provenance",
    "command_line",
    "git_commit",
    "record_toml",
    "write_record",
    "read_record",
    "toml_value",
]

RECORDS_DIR = REPO_ROOT / "docs" / "tuning"


def git_commit(root: Path = REPO_ROOT) -> str:
    """The checkout's commit (``"<hash>-dirty"`` with uncommitted changes), or ``"unknown"`` outside git."""
    try:
        head = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return f"{head}-dirty" if dirty else head


def command_line(default: str) -> str:
    """``st3m ARGS`` as this process was started (``default`` when run without arguments)."""
    argv = " ".join(shlex.quote(a) for a in sys.argv[1:])
    return f"st3m {argv}" if argv else default


def provenance(command: str, vehicle: VehicleParams, **settings: Any) -> dict[str, Any]:
    """The ``[provenance]`` table of a record: command, commit, UTC date, vehicle and its hash, then
    ``settings`` (strings, numbers, booleans or lists of them)."""
    now = datetime.datetime.now(datetime.UTC).replace(microsecond=0)
    return {
        "command": command,
        "commit": git_commit(),
        "date": now.isoformat(),
        "vehicle": vehicle.name,
        "vehicle_sha256": vehicle.sha256,
        **settings,
    }


def toml_value(v: Any) -> str:
    """One TOML value: a string, bool, int, float, list or (inline) table of them."""
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if v == v and abs(v) != float("inf") else '"nan"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {toml_value(x)}" for k, x in v.items() if x is not None) + " }"
    raise St3mError(f"a tuning record cannot hold {type(v).__name__} values ({v!r})")


def _key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else toml_value(k)


def record_toml(title: str, prov: dict[str, Any], result: dict[str, Any], rows: list[dict[str, Any]]) -> str:
    """The text of a record: a comment line, ``[provenance]``, ``[result]``, then one ``[[rows]]`` each."""
    lines = [f"# {title}", "", "[provenance]"]
    lines += [f"{_key(k)} = {toml_value(v)}" for k, v in prov.items() if v is not None]
    lines += ["", "[result]"]
    lines += [f"{_key(k)} = {toml_value(v)}" for k, v in result.items() if v is not None]
    for row in rows:
        lines += ["", "[[rows]]"]
        lines += [f"{_key(k)} = {toml_value(v)}" for k, v in row.items() if v is not None]
    return "\n".join(lines) + "\n"


def write_record(path: str | Path, text: str) -> Path:
    """Write a record's text to ``path`` (its folder created); an unwritable path is a St3mError."""
    p = check_output_path(path, "tuning record", "sweep.toml")
    try:
        p.write_text(text)
    except OSError as exc:
        why = exc.strerror or exc
        raise St3mError(f"cannot write the tuning record {p}: {why}; choose another --out") from None
    return p


def read_record(path: str | Path) -> dict[str, Any]:
    """A record as a dict (``provenance``, ``result``, ``rows``); a bad file is a St3mError."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text())
    except OSError as exc:
        raise St3mError(f"cannot read the tuning record {p}: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise St3mError(f"{p}: not valid TOML: {exc}") from None
    for key in ("provenance", "result", "rows"):
        if key not in data:
            raise St3mError(f"{p}: missing [{key}] in the tuning record")
    return data
