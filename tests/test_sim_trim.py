import math

import pytest

from st3m.errors import St3mError
from st3m.sim.ptable import SimOptions
from st3m.sim.trim import cruise_trim, hover_trim, paper_closed_form


def test_numeric_hover_trim_equals_paper_closed_form(vehicle):
    t = hover_trim(vehicle, SimOptions.paper())
    cf = paper_closed_form(vehicle)
    assert t.roll == pytest.approx(0.0, abs=1e-12)
    assert t.pitch == pytest.approx(cf["theta"], rel=1e-6)
    assert t.mu[0] == pytest.approx(cf["mu"], rel=1e-6)
    assert t.mu[1] == pytest.approx(cf["mu"], rel=1e-6)
    for i in (1, 2, 3):
        assert t.omega[i - 1] == pytest.approx(cf[f"omega_{i}"], rel=1e-6)


@pytest.mark.parametrize("mu_deg", [0, 20, 45, 60, 80])
def test_hover_trim_at_any_tilt(vehicle, mu_deg):
    t = hover_trim(vehicle, SimOptions(), math.radians(mu_deg))
    assert t.residual < 1e-9
    assert sum(t.mu) / 2 == pytest.approx(math.radians(mu_deg), abs=1e-12)
    # the airframe pitches up so the tilted thrust stays vertical
    if mu_deg >= 20:
        assert 0.5 * math.radians(mu_deg) < t.pitch < math.radians(mu_deg)


def test_hover_tilt_outside_travel_is_an_error(vehicle):
    with pytest.raises(St3mError, match="outside the servo travel"):
        hover_trim(vehicle, SimOptions(), math.radians(120))


def test_cruise_trim_needs_less_rear_thrust_than_hover(vehicle):
    h = hover_trim(vehicle, SimOptions())
    c = cruise_trim(vehicle, 25.0)
    assert c.residual < 1e-9
    assert abs(math.degrees(c.pitch)) < 10
    assert sum(c.throttle) < sum(h.throttle)


def test_cruise_trim_without_wing_is_refused(vehicle):
    with pytest.raises(St3mError, match="wing"):
        cruise_trim(vehicle, 25.0, SimOptions(wing=False))


@pytest.mark.parametrize("airspeed", [math.nan, math.inf, -math.inf, 0.0, -5.0])
def test_cruise_trim_refuses_a_non_finite_or_non_positive_airspeed(vehicle, airspeed):
    with pytest.raises(St3mError, match="airspeed must be a finite number > 0"):
        cruise_trim(vehicle, airspeed)


@pytest.mark.parametrize("kind", ["hover", "cruise"])
def test_trim_refuses_a_non_finite_solution(vehicle, kind):
    # mass_kg = 1e308 weighs inf N: before, the NaN residual passed `res > 1e-6` and the trim was "converged"
    import dataclasses

    heavy = dataclasses.replace(vehicle, mass=dataclasses.replace(vehicle.mass, mass_kg=1e308))
    with pytest.raises(St3mError, match="non-finite result"):
        hover_trim(heavy) if kind == "hover" else cruise_trim(heavy, 20.0)


def test_cli_trim_nan_airspeed_is_exit_code_2(capsys):
    from st3m.cli.main import main

    assert main(["trim", "--airspeed", "nan", "--json"]) == 2
    assert "airspeed must be a finite number" in capsys.readouterr().err


def test_paper_model_with_a_tilt_says_it_has_one_equilibrium(vehicle):
    cf = paper_closed_form(vehicle)
    with pytest.raises(St3mError) as ei:
        hover_trim(vehicle, SimOptions.paper(), math.radians(30))
    msg = str(ei.value)
    assert f"mu_trim = {math.degrees(cf['mu']):.2f} deg" in msg and "2.29 deg" in msg
    assert "--mu" in msg and "--paper" in msg
    assert "thrust_to_weight" not in msg  # not the generic "did not converge" advice
