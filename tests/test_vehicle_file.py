import json
import re

import pytest

from st3m.cli.main import main
from st3m.errors import St3mError
from st3m.sim.params import DEFAULT_VEHICLE, load_vehicle

BASE = DEFAULT_VEHICLE.read_text()


def _write(tmp_path, text):
    p = tmp_path / "v.toml"
    p.write_text(text)
    return p


def test_default_vehicle_matches_table_one(vehicle):
    assert vehicle.m == 1.0
    assert vehicle.geometry.body_length_m == 0.7
    assert vehicle.geometry.wing_span_m == 0.5
    assert vehicle.rotor.thrust_to_weight == 4.0
    assert vehicle.battery.cells == 4 and vehicle.battery.capacity_mah == 1300
    # k_f derived from thrust/weight: 3 rotors at full speed lift 4 m g
    assert 3 * vehicle.max_thrust_per_rotor_n == pytest.approx(4 * vehicle.weight_n)


def test_every_number_in_the_default_file_says_where_it_comes_from():
    for line in BASE.splitlines():
        if re.match(r"^\s*\w+\s*=\s*-?[0-9]", line):
            assert re.search(r"\[(Table I|derived|assumed)\]", line), line


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda s: s.replace("mass_kg = 1.0", "mass_kg = -1.0"), r"mass\.mass_kg.*> 0"),
        (lambda s: s.replace("ixx_kgm2 = 0.0100", ""), r"missing key mass\.ixx_kgm2"),
        (lambda s: s.replace("l1_m = 0.300", 'l1_m = "far"'), r"geometry\.l1_m must be a number"),
        (lambda s: s.replace("l1_m = 0.300", "l1_m = 0.650"), r"geometry\.l1_m \+ l2_m"),
        (lambda s: s.replace("l3_m = 0.200", "l3_m = 0.400"), r"geometry\.l3_m"),
        (lambda s: s.replace("cells = 4", "cells = 4.5"), r"battery\.cells must be an integer"),
        (
            lambda s: s.replace("friction = 0.6", "friction = 0.6\nfriciton = 1"),
            r"unknown key.*ground\.friciton",
        ),
        (lambda s: s.replace("[imu]", "[imu\n"), r"not valid TOML"),
        (lambda s: s.replace("spin_2 = 1 ", "spin_2 = 2 "), r"rotor\.spin_2"),
        (lambda s: s.replace("esc_max_us = 2000.0", "esc_max_us = 2400.0"), r"esc_max_us <= 2250"),
    ],
)
def test_bad_vehicle_files_name_the_key_and_the_file(tmp_path, edit, match):
    p = _write(tmp_path, edit(BASE))
    with pytest.raises(St3mError, match=match) as exc:
        load_vehicle(p)
    assert str(p) in str(exc.value)


def test_missing_vehicle_file():
    with pytest.raises(St3mError, match="not found"):
        load_vehicle("/nonexistent/vehicle.toml")


def test_cli_vehicle_show_json(capsys):
    assert main(["vehicle", "show", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["mass"]["mass_kg"] == 1.0
    assert d["derived"]["k_f_n_s2_rad2"] > 0


def test_cli_bad_vehicle_is_exit_code_2(tmp_path, capsys):
    p = _write(tmp_path, BASE.replace("mass_kg = 1.0", "mass_kg = 0"))
    assert main(["vehicle", "show", "--vehicle", str(p)]) == 2
    assert "mass_kg" in capsys.readouterr().err


def test_cli_trim_json_matches_closed_form(capsys):
    assert main(["trim", "--paper", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["pitch"] == pytest.approx(d["paper_closed_form"]["theta"], rel=1e-6)


def test_cli_exit_codes_reach_the_shell():
    import typer

    from st3m.cli.main import app

    @app.command("_exit_probe", hidden=True)
    def _probe(code: int) -> None:
        raise typer.Exit(code)

    assert main(["_exit_probe", "3"]) == 3
    assert main(["_exit_probe", "0"]) == 0
    assert main(["no-such-command"]) == 2  # click usage error


@pytest.mark.parametrize(
    "edit",
    [
        lambda s: s.replace("omega_max_rad_s = 2600.0", "omega_max_rad_s = 1e-300"),  # squares to 0
        lambda s: s.replace("mass_kg = 1.0", "mass_kg = 1e308"),  # weighs inf N
    ],
)
def test_non_physical_derived_constants_are_refused(tmp_path, edit):
    p = _write(tmp_path, edit(BASE))
    with pytest.raises(St3mError, match=r"no finite, positive weight and thrust constant k_f") as exc:
        load_vehicle(p)
    assert str(p) in str(exc.value) and "omega_max_rad_s" in str(exc.value)
