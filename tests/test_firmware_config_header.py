"""The generated vehicle header: reproducible, derived from the vehicle file, checked inputs."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from st3m.cli.main import main
from st3m.errors import St3mError
from st3m.firmware import config_header as ch
from st3m.firmware.core import config_from_vehicle, default_config
from st3m.sim.params import load_vehicle
from st3m.sim.ptable import SimOptions
from st3m.sim.trim import hover_trim


def test_committed_header_is_fresh_for_the_vehicle_and_its_trim():
    """Editing the vehicle file (or the trim solver) without `st3m firmware-config` fails here."""
    why = ch.stale_reason(load_vehicle())
    assert why is None, f"{why}; regenerate it with `st3m firmware-config`"
    text = ch.HEADER_PATH.read_text(encoding="utf-8")
    assert ch.generate(load_vehicle()) == text  # the default path: hover values from the trim


def test_hover_setpoints_are_the_trim_means():
    v = load_vehicle()
    t = hover_trim(v, SimOptions())
    h, mu = ch.hover_setpoints(v)
    assert h == pytest.approx(float(np.mean(t.throttle)), abs=1e-6)
    assert mu == pytest.approx(float(np.mean(t.mu)), abs=1e-6)
    assert h == round(h, ch.TRIM_DECIMALS) and mu == round(mu, ch.TRIM_DECIMALS)
    # the trim holds the vehicle; its throttles are within a percent of each other, so one
    # hover throttle for all three loses little (the tilts are -/+: see the module docstring)
    assert max(t.throttle) - min(t.throttle) < 0.01
    assert 0.3 < h < 0.7


def test_stale_when_the_vehicle_changes(tmp_path):
    v = load_vehicle()
    out = tmp_path / "cfg.h"
    ch.write_header(v, path=out)
    assert ch.stale_reason(v, out) is None
    heavier = dataclasses.replace(v, mass=dataclasses.replace(v.mass, mass_kg=v.mass.mass_kg * 1.1))
    assert ch.stale_reason(heavier, out) is not None  # the gains change
    # a header made with another hover throttle than the trim's
    ch.write_header(v, 0.45, 0.0, path=out)
    why = ch.stale_reason(v, out)
    assert why is not None and "trim" in why
    # a hand edit is noticed even when the trim values still match
    ch.write_header(v, path=out)
    out.write_text(out.read_text().replace("0.25f ", "0.30f "))
    assert "differs" in ch.stale_reason(v, out)
    assert "does not exist" in ch.stale_reason(v, tmp_path / "missing.h")


def test_cli_firmware_config_writes_and_checks(tmp_path, capsys):
    out = tmp_path / "cfg.h"
    assert main(["firmware-config", "--out", str(out), "--check"]) == 1  # missing
    assert main(["firmware-config", "--out", str(out)]) == 0
    assert ch.generated_args(out.read_text()) == ch.hover_setpoints(load_vehicle())
    assert main(["firmware-config", "--out", str(out), "--check"]) == 0
    out.write_text(out.read_text().replace("hover_throttle=", "hover_throttle=x"))
    assert main(["firmware-config", "--out", str(out), "--check"]) == 1
    assert main(["firmware-config", "--check"]) == 0  # the committed header
    assert main(["firmware-config", "--vehicle", str(tmp_path / "nope.toml"), "--out", str(out)]) == 2


def test_values_known_answers():
    v = load_vehicle()
    vals = ch.config_values(v, 0.5, 0.0)
    assert vals["esc_min_us"] == 1000.0 and vals["esc_max_us"] == 2000.0
    assert vals["tilt_min_rad"] == pytest.approx(-math.pi / 2)
    assert vals["tilt_max_rad"] == pytest.approx(math.pi / 2)
    assert vals["descent_throttle"] == pytest.approx(0.85 * 0.5)
    # the vehicle file's 20 s is a floor: the descent from 30 m at 1 m/s, with 50 % margin, needs 45 s
    assert vals["descend_max_us"] == 45_000_000
    assert vals["descent_rate_m_s"] == 1.0
    # vertical-speed loop: b = 2 g / 0.5; kp = 2 * 0.9 * 1.5 / b, ki = 1.5^2 / b
    b_vz = 2.0 * 9.80665 / 0.5
    assert vals["vz_kp"] == pytest.approx(2.7 / b_vz)
    assert vals["vz_ki"] == pytest.approx(2.25 / b_vz)
    long = dataclasses.replace(v, firmware=dataclasses.replace(v.firmware, failsafe_descend_max_s=90.0))
    assert ch.config_values(long, 0.5, 0.0)["descend_max_us"] == 90_000_000
    # T_max = 4 * 1 kg * g / 3; k = 2 T_max * 0.5; b_roll = 0.2 k / 0.01; kp = 36 / b
    t_max = 4.0 * 9.80665 / 3.0
    b_roll = 0.2 * t_max / 0.01
    b_pitch = 0.45 * t_max / 0.03
    assert vals["level_kp_roll"] == pytest.approx(36.0 / b_roll)
    assert vals["level_kd_roll"] == pytest.approx(2 * 0.7 * 6.0 / b_roll)
    assert vals["level_kp_pitch"] == pytest.approx(36.0 / b_pitch)
    assert vals["level_kd_pitch"] == pytest.approx(2 * 0.7 * 6.0 / b_pitch)


def test_header_text_is_valid_c_literals():
    text = ch.generate(load_vehicle(), 0.5, 0.0)
    assert "#define ST3M_VC_ESC_MIN_US" in text
    assert "1000.0f" in text and "45000000u" in text
    assert ch.generated_args(text) == (0.5, 0.0)


@pytest.mark.parametrize("h", [0.0, 1.0, -0.1, float("nan"), float("inf")])
def test_bad_hover_throttle(h):
    with pytest.raises(St3mError, match="hover_throttle"):
        ch.generate(load_vehicle(), h, 0.0)


@pytest.mark.parametrize("mu", [2.0, -1.6, float("nan")])
def test_bad_hover_tilt(mu):
    with pytest.raises(St3mError, match="hover_tilt"):
        ch.generate(load_vehicle(), 0.5, mu)


def test_hover_tilt_beyond_servo_pulse_range():
    v = load_vehicle()
    fw = dataclasses.replace(v.firmware, servo_max_us=1600.0)
    narrow = dataclasses.replace(v, firmware=fw)
    with pytest.raises(St3mError, match="servo 1"):
        ch.generate(narrow, 0.5, 0.5)


def test_runtime_config_equals_compiled_defaults():
    """config_from_vehicle (sim-device) == the C defaults compiled from the header, trim included."""
    text = ch.HEADER_PATH.read_text(encoding="utf-8")
    h, mu = ch.generated_args(text)
    a = default_config()
    assert bytes(a) == bytes(config_from_vehicle(load_vehicle(), h, mu))
    assert bytes(a) == bytes(config_from_vehicle(load_vehicle()))  # default: from the trim
    assert a.hover_throttle == pytest.approx(ch.hover_setpoints(load_vehicle())[0])


def test_main_writes_header(tmp_path):
    out = tmp_path / "cfg.h"
    assert ch.main(["--hover-throttle", "0.45", "--hover-tilt", "0.01", "--out", str(out)]) == 0
    assert ch.generated_args(out.read_text()) == (0.45, 0.01)
    assert "trim" in ch.stale_reason(load_vehicle(), out)  # an override is not the trim
    assert ch.main(["--out", str(out)]) == 0
    assert ch.generated_args(out.read_text()) == ch.hover_setpoints(load_vehicle())
    with pytest.raises(SystemExit):
        ch.main(["--hover-throttle", "1.5", "--hover-tilt", "0", "--out", str(out)])
