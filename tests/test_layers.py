"""The layer contract (pyproject.toml [tool.importlinter], docs/ARCHITECTURE.md "Layers") holds for the
tree, and fails on a deliberate violation: an import from a lower layer into a higher one."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("importlinter")

REPO = Path(__file__).resolve().parents[1]
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")


def _lint(python_dir: Path, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(python_dir)}
    return subprocess.run(
        [str(LINT_IMPORTS), "--no-cache", "--no-logo", str(REPO / "pyproject.toml")],
        cwd=cwd, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip


def _copy_tree(tmp_path: Path) -> Path:
    dst = tmp_path / "python"
    shutil.copytree(REPO / "python" / "st3m", dst / "st3m", ignore=shutil.ignore_patterns("__pycache__"))
    return dst


def test_the_tree_keeps_the_layers(tmp_path):
    res = _lint(REPO / "python", tmp_path)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "1 kept, 0 broken" in res.stdout


@pytest.mark.parametrize(
    "where, line, arrow",
    [
        ("sim/_violation.py", "from st3m.flight import log\n", "st3m.sim._violation -> st3m.flight"),
        ("control/_violation.py", "import st3m.eval.run\n", "st3m.control._violation -> st3m.eval.run"),
        ("flight/_violation.py", "from st3m.link import log\n", "st3m.flight._violation -> st3m.link"),
        ("sim/_violation.py", "from st3m.protocol import codec\n", "st3m.sim._violation -> st3m.protocol"),
    ],
)
def test_an_upward_import_breaks_the_contract(tmp_path, where, line, arrow):
    python_dir = _copy_tree(tmp_path)
    (python_dir / "st3m" / where).write_text(f'"""A deliberate layer violation."""\n\n{line}')
    res = _lint(python_dir, tmp_path)
    assert res.returncode == 1, res.stdout + res.stderr
    assert "BROKEN" in res.stdout and arrow in res.stdout, res.stdout
