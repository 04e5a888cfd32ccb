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
