"""The generated vehicle header: reproducible, derived from the vehicle file, checked inputs."""

from __future__ import annotations

import dataclasses
import math

import pytest

from st3m.errors import St3mError
from st3m.firmware import config_header as ch
from st3m.firmware.core import config_from_vehicle, default_config
from st3m.sim.params import load_vehicle


def test_committed_header_is_regenerated_exactly():
    text = ch.HEADER_PATH.read_text(encoding="utf-8")
    hover_throttle, hover_tilt = ch.generated_args(text)
    assert ch.generate(load_vehicle(), hover_throttle, hover_tilt) == text, (
        "st3m_vehicle_config.h is stale: regenerate it with "
        "`python -m st3m.firmware.config_header --hover-throttle H --hover-tilt MU`"
    )


def test_values_known_answers():
    v = load_vehicle()
    vals = ch.config_values(v, 0.5, 0.0)
    assert vals["esc_min_us"] == 1000.0 and vals["esc_max_us"] == 2000.0
    assert vals["tilt_min_rad"] == pytest.approx(-math.pi / 2)
    assert vals["tilt_max_rad"] == pytest.approx(math.pi / 2)
    assert vals["descent_throttle"] == pytest.approx(0.85 * 0.5)
    assert vals["descend_max_us"] == 20_000_000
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
    assert "1000.0f" in text and "20000000u" in text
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
    """config_from_vehicle (sim-device) == the C defaults compiled from the header."""
    text = ch.HEADER_PATH.read_text(encoding="utf-8")
    h, mu = ch.generated_args(text)
    a, b = default_config(), config_from_vehicle(load_vehicle(), h, mu)
    assert bytes(a) == bytes(b)


def test_main_writes_header(tmp_path):
    out = tmp_path / "cfg.h"
    assert ch.main(["--hover-throttle", "0.45", "--hover-tilt", "0.01", "--out", str(out)]) == 0
    assert ch.generated_args(out.read_text()) == (0.45, 0.01)
    with pytest.raises(SystemExit):
        ch.main(["--hover-throttle", "1.5", "--hover-tilt", "0", "--out", str(out)])
