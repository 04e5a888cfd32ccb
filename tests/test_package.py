"""An installable package: the shipped policy is package data, defaults never name the checkout,
`st3m --version`, `st3m bench policy --policy FILE`, and a policy flown on another vehicle file warns.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import warnings
import zipfile

import pytest
from typer.testing import CliRunner

from st3m import __version__
from st3m.cli.main import app, main
from st3m.control.factory import DEFAULT_POLICY, make_controller
from st3m.control.onnx_policy import OnnxPolicy
from st3m.errors import St3mError, St3mWarning
from st3m.paths import PACKAGE_DIR, POLICY_DIR, REPO_ROOT, SHIPPED_POLICY
from st3m.sim.params import DEFAULT_VEHICLE, load_vehicle


# ---------------------------------------------------------------- package data
def test_the_shipped_policy_is_package_data():
    assert SHIPPED_POLICY == DEFAULT_POLICY and SHIPPED_POLICY.is_file()
    assert POLICY_DIR.parent == PACKAGE_DIR  # inside the package, not in the checkout's export/
    assert (POLICY_DIR / "st3m_policy.h").is_file() and (POLICY_DIR / "run_config.json").is_file()


@pytest.mark.slow
def test_the_wheel_carries_the_shipped_policy(tmp_path):
    # build from a copy, so the checkout gets no build/ or egg-info
    src = tmp_path / "src"
    src.mkdir()
    for f in ("pyproject.toml", "README.md"):
        shutil.copy(REPO_ROOT / f, src / f)
    shutil.copytree(REPO_ROOT / "python", src / "python", ignore=shutil.ignore_patterns("__pycache__"))
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(tmp_path / "wheel"),
            str(src),
        ],  # fmt: skip
        capture_output=True,
        text=True,
    )
    if r.returncode != 0 and "No module named" in r.stderr:
        pytest.skip(f"cannot build a wheel here: {r.stderr.strip()[-200:]}")
    assert r.returncode == 0, r.stderr
    (whl,) = (tmp_path / "wheel").glob("st3m-*.whl")
    names = set(zipfile.ZipFile(whl).namelist())
    for f in ("st3m/data/policy.onnx", "st3m/data/st3m_policy.h", "st3m/data/run_config.json",
              "st3m/vehicles/default.toml"):  # fmt: skip
        assert f in names, f


# ---------------------------------------------------------------- defaults and --version
def _help(*cmd: str) -> str:
    r = CliRunner().invoke(app, [*cmd, "--help"], env={"COLUMNS": "200"})
    assert r.exit_code == 0, r.output
    return r.output


@pytest.mark.parametrize(
    "cmd",
    [
        ("export",),
        ("eval",),
        ("demo",),
        ("link",),
        ("reproduce",),
        ("bench", "policy"),
        ("tune-planner",),
        ("bench", "link"),
    ],  # fmt: skip
)
def test_help_never_names_the_checkout(cmd):
    # before: `st3m export --help` showed [default: /path/of/the/install/export]
    assert str(REPO_ROOT) not in _help(*cmd)


def test_export_default_out_is_the_current_folder():
    assert "[default: export]" in _help("export")


def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"st3m {__version__}"


# ---------------------------------------------------------------- bench policy takes the shipped .onnx
def test_weights_from_onnx_rebuild_the_shipped_header():
    # known answer: the header generated from the ONNX's own weights is the shipped header, byte for byte
    pytest.importorskip("onnx")
    from st3m.export.c_header import render_header
    from st3m.export.onnx import weights_from_onnx

    pw = weights_from_onnx(SHIPPED_POLICY)
    assert pw.hidden == (64, 64) and pw.obs_dim == 20 and pw.act_dim == 5
    assert render_header(pw) == (POLICY_DIR / "st3m_policy.h").read_text()


def test_weights_from_onnx_refuses_other_files(tmp_path):
    pytest.importorskip("onnx")
    from st3m.export.onnx import weights_from_onnx

    bad = tmp_path / "x.onnx"
    bad.write_bytes(b"not a model")
    with pytest.raises(St3mError, match="not an ONNX model"):
        weights_from_onnx(bad)
    with pytest.raises(St3mError, match="does not exist"):
        weights_from_onnx(tmp_path / "missing.onnx")


def test_bench_policy_refuses_model_and_policy_together(capsys):
    assert main(["bench", "policy", "--model", "runs/x", "--policy", str(SHIPPED_POLICY)]) == 2
    assert "not both" in capsys.readouterr().err


@pytest.mark.slow
def test_bench_policy_times_the_given_onnx(tmp_path, capsys):
    # before: no --policy option; without a run it timed an untrained net of the shipped shape
    pytest.importorskip("onnx")
    import json

    p = tmp_path / "mine.onnx"
    shutil.copy(SHIPPED_POLICY, p)
    assert main(["bench", "policy", "--policy", str(p), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["model"] == str(p) and res["macs"] == 20 * 64 + 64 * 64 + 64 * 5
    assert res["onnxruntime_us"] > 0 and res["c_host_us"] > 0


# ---------------------------------------------------------------- a policy on another vehicle file
@pytest.fixture
def heavier(tmp_path):
    p = tmp_path / "heavier.toml"
    text = DEFAULT_VEHICLE.read_text()
    assert "mass_kg = 1.0 " in text
    p.write_text(text.replace("mass_kg = 1.0 ", "mass_kg = 1.3 ", 1))
    return p


def test_vehicle_mismatch_known_answers(heavier):
    pol = OnnxPolicy(SHIPPED_POLICY)
    assert pol.vehicle_mismatch(load_vehicle()) is None  # trained on the default file
    why = pol.vehicle_mismatch(load_vehicle(heavier))
    assert why is not None and pol.vehicle_sha256[:12] in why and str(heavier) in why
    assert "st3m train --vehicle" in why


def test_make_controller_warns_for_another_vehicle(heavier):
    with pytest.warns(St3mWarning, match="was trained for vehicle"):
        make_controller("st3m", load_vehicle(heavier))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        make_controller("st3m", load_vehicle())  # its own vehicle: no warning


def test_cli_prints_the_vehicle_warning_as_one_line(heavier, tmp_path, capsys):
    csv = tmp_path / "h.csv"
    csv.write_text("t,x,y,z\n0,0,0,-5\n1,0,0,-5\n")
    assert main(["eval", "--controller", "st3m", "--seeds", "1", "--trajectory", str(csv),
                 "--vehicle", str(heavier)]) == 0  # fmt: skip
    err = capsys.readouterr().err
    assert err.count("warning: policy") == 1 and "UserWarning" not in err and "run.py" not in err
