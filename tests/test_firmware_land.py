"""The land detector through the host library (st3m.firmware.land), its hint and probe (control.touchdown).

Known answers with the clock stepped by hand (10 ms, the TELEMETRY rate):
a landing is LANDED 0.3 s after the probe begins, a gust in a hover is
found airborne by the probe, a vehicle on the gear before the flight has
been up is never probed, and bad input is refused with a clear error.
"""

from __future__ import annotations

import math
from dataclasses import asdict

import numpy as np
import pytest

from st3m.control.touchdown import Touchdown, TouchdownConfig, own_landing
from st3m.errors import St3mError
from st3m.firmware.land import LandDetector, LandDetectorConfig, LandVerdict, c_default_land_config

G = 9.80665
GEAR = 0.06
HOVER = (0.45, 0.45, 0.40)


def _f(g_units: float) -> tuple[float, float, float]:
    return (0.0, 0.0, -g_units * G)


def test_python_defaults_are_the_c_defaults():
    c, py = asdict(c_default_land_config()), asdict(LandDetectorConfig())
    assert c == pytest.approx(py, rel=1e-6)


@pytest.mark.parametrize(
    "kw",
    [
        {"impact_m_s2": -1.0},
        {"accel_tol_m_s2": 0.0},
        {"accel_std_m_s2": math.nan},
        {"lpf_tau_s": 11.0},
        {"bucket_us": 0},
        {"probe_us": -5},
        {"probe_us": 0},
        {"probe_us": 150_000, "lpf_tau_s": 0.05},
        {"still_us": 1.5},
        {"probe_on_impact": 2},
    ],
)
def test_bad_detector_config_is_refused(kw):
    with pytest.raises(St3mError, match=next(iter(kw))):
        LandDetectorConfig(**kw)


def test_a_landing_is_landed_after_the_probe():
    d = LandDetector()
    t = 1_000_000
    verdicts = []
    for k in range(200):  # 2 s of steady descent at 1 g, 30 ms of impact, then at rest
        t += 10_000
        g = 3.0 if 100 <= k < 103 else 1.0
        assert d.feed(_f(g), (0.0, 0.0, 0.0), t)
        verdicts.append(d.step(t, True))
    first_probe = verdicts.index(LandVerdict.PROBING)
    landed = verdicts.index(LandVerdict.LANDED)
    # the probe begins at the impact (k = 100); LANDED once the window (100 ms) has been still for
    # 250 ms after the impact's end (k = 103), the probe 300 ms old
    assert first_probe == 100
    assert 103 + 35 <= landed <= 103 + 40
    # the failsafe's order (probe_on_impact 0): stillness first, then the probe, LANDED 0.3 s on
    d = LandDetector(LandDetectorConfig(probe_on_impact=0))
    t, verdicts = 1_000_000, []
    for k in range(200):
        t += 10_000
        d.feed(_f(3.0 if 100 <= k < 103 else 1.0), (0.0, 0.0, 0.0), t)
        verdicts.append(d.step(t, True))
    first_probe = verdicts.index(LandVerdict.PROBING)
    assert 103 + 25 <= first_probe <= 103 + 40 and verdicts.index(LandVerdict.LANDED) - first_probe == 30
    assert d.info()["impacts"] == 1 and d.info()["probes"] == 1
    mean, std, gyro = d.window()
    assert mean == pytest.approx(0.0, abs=1e-4) and std < 1e-3 and gyro == 0.0


def test_non_finite_samples_are_ignored_and_counted_by_touchdown():
    d = LandDetector()
    assert not d.feed((math.nan, 0.0, 0.0), (0.0, 0.0, 0.0), 10)
    assert not d.feed(_f(1.0), (0.0, math.inf, 0.0), 20)
    assert math.isnan(d.window()[0])
    td = Touchdown(HOVER, GEAR)
    td.update(10_000, (math.nan, 0, 0), (0, 0, 0), np.zeros(3), np.zeros(3))
    assert td.bad_samples == 1


def _fly(td: Touchdown, heights, g_of, t0=1_000_000):
    """Feed one tick per (est height, target height) with |f| = g_of(k, probing) g; verdicts."""
    out = []
    t = t0
    for k, (h_est, h_tgt) in enumerate(heights):
        t += 10_000
        probing = td.verdict is LandVerdict.PROBING
        v = td.update(
            t,
            _f(g_of(k, probing)),
            (0, 0, 0),
            np.array([0, 0, -h_est - GEAR]),
            np.array([0, 0, -h_tgt - GEAR]),
        )
        out.append(v)
    return out


def test_before_the_flight_has_been_up_nothing_is_probed():
    td = Touchdown(HOVER, GEAR)
    v = _fly(td, [(0.0, 0.0)] * 500, lambda k, p: 3.0 if k == 10 else 1.0)
    assert set(v) == {LandVerdict.AIRBORNE} and not td.flown


def test_a_landing_on_an_estimate_a_metre_high_is_landed():
    """The estimate says 1 m up while the vehicle rests on the gear; the target has sunk below ground."""
    td = Touchdown(HOVER, GEAR)
    heights = [(10.0, 10.0)] * 50 + [(1.0, -0.5)] * 300
    v = _fly(td, heights, lambda k, p: 3.0 if k == 60 else 1.0)
    assert LandVerdict.LANDED in v and td.landed_t_us is not None
    assert v.index(LandVerdict.PROBING) < v.index(LandVerdict.LANDED)


def test_high_up_the_hint_is_false_and_an_impact_is_forgotten():
    td = Touchdown(HOVER, GEAR)
    # a gust at 20 m (hint false), then 2 s at 4 m: the 20 m impact must not count
    heights = [(20.0, 20.0)] * 100 + [(4.0, 4.0)] * 120
    v = _fly(td, heights, lambda k, p: 0.5 if p else (3.0 if k == 50 else 1.0))
    assert LandVerdict.PROBING not in v and td.info()["impacts"] == 1


def test_a_gust_in_a_low_hover_is_probed_airborne_never_landed():
    td = Touchdown(HOVER, GEAR)
    heights = [(10.0, 10.0)] * 20 + [(3.0, 3.0)] * 1000
    v = _fly(td, heights, lambda k, p: 0.5 if p else (2.5 if 40 <= k < 43 else 1.0))
    info = td.info()
    assert LandVerdict.LANDED not in v and info["probes"] >= 1 and info["probes_airborne"] == info["probes"]


def _fly_delayed(td: Touchdown, heights, g_of, acted_after: int, t0=1_000_000):
    """As :func:`_fly`, but the probe acts (and is acknowledged) only ``acted_after`` ticks after it
    begins: a radio's round trip. ``g_of(k, acting)``."""
    out, t, begun = [], t0, None
    for k, (h_est, h_tgt) in enumerate(heights):
        t += 10_000
        if td.verdict is LandVerdict.PROBING and begun is None:
            begun = k
        elif td.verdict is not LandVerdict.PROBING:
            begun = None
        acting = begun is not None and k - begun >= acted_after
        v = td.update(t, _f(g_of(k, acting)), (0, 0, 0), np.array([0, 0, -h_est - GEAR]),
                      np.array([0, 0, -h_tgt - GEAR]), probe_acked=acting)  # fmt: skip
        out.append(v)
    return out


@pytest.mark.parametrize("delay_ticks", [25, 60, 200])
def test_a_probe_the_link_delays_or_loses_is_never_landed_in_the_air(delay_ticks):
    """A gust at 3 m starts a probe; the vehicle hovers (1 g, as still as the gear) until the probe's
    COMMAND arrives 250-600 ms later (or never, within the probe's 1.5 s): LANDED must not come from
    the hover. Without the acknowledgement the detector alone says LANDED 0.3 s after the gust."""
    heights = [(10.0, 10.0)] * 20 + [(3.0, 3.0)] * 600
    g = lambda k, acting: 0.5 if acting else (2.5 if 40 <= k < 43 else 1.0)  # noqa: E731
    v = _fly_delayed(Touchdown(HOVER, GEAR), heights, g, delay_ticks)
    assert LandVerdict.PROBING in v and LandVerdict.LANDED not in v
    unacked = _fly(Touchdown(HOVER, GEAR), heights, lambda k, p: 2.5 if 40 <= k < 43 else 1.0)
    assert LandVerdict.LANDED in unacked  # the hazard the acknowledgement closes


def test_on_the_gear_a_delayed_probe_is_landed_once_it_has_acted():
    heights = [(10.0, 10.0)] * 50 + [(0.0, -0.5)] * 300
    td = Touchdown(HOVER, GEAR)
    v = _fly_delayed(td, heights, lambda k, acting: 3.0 if k == 60 else 1.0, acted_after=30)
    first = v.index(LandVerdict.PROBING)
    landed = v.index(LandVerdict.LANDED)
    assert landed - first >= 30 + 30  # the round trip, then confirm_s (0.3 s) of the probe acting


def test_rearm_forgets_an_impact_from_the_flight():
    td = Touchdown(HOVER, GEAR)
    _fly(td, [(10.0, 10.0)] * 20 + [(3.0, 3.0)] * 10, lambda k, p: 2.5 if k == 25 else 1.0)
    assert td.info()["impact_seen"]
    td.rearm()
    assert not td.info()["impact_seen"] and td.verdict is LandVerdict.AIRBORNE


def test_the_probe_never_adds_thrust():
    td = Touchdown(HOVER, GEAR)
    assert td.probe((0.1, 0.9, 0.3)) == pytest.approx((0.1, 0.225, 0.2))
    with pytest.raises(ValueError):
        td.probe((0.1, 0.2))


def test_a_climbing_target_is_never_probed():
    td = Touchdown(HOVER, GEAR)
    heights = [(10.0, 10.0)] * 20 + [(1.0 + 0.01 * k, 1.0 + 0.01 * k) for k in range(300)]
    v = _fly(td, heights, lambda k, p: 3.0 if k == 30 else 1.0)
    assert LandVerdict.PROBING not in v


def test_the_probe_is_half_of_each_rotors_trim_and_bad_input_is_refused():
    td = Touchdown(HOVER, GEAR)
    assert td.probe() == pytest.approx((0.225, 0.225, 0.2))
    with pytest.raises(St3mError, match="hover_throttle"):
        Touchdown((0.5, 1.2, 0.4), GEAR)
    with pytest.raises(St3mError, match="gear_height_m"):
        Touchdown(HOVER, math.nan)
    with pytest.raises(St3mError, match="probe_frac"):
        TouchdownConfig(probe_frac=1.0)
    with pytest.raises(St3mError, match="hint_height_m"):
        TouchdownConfig(hint_height_m=0.0)


def test_own_landing_turns_the_controllers_altitude_test_off(vehicle):
    from st3m.control.factory import make_controller
    from st3m.control.land import landed

    pid = make_controller("pid", vehicle)
    own_landing(pid)
    z = np.array([[0.0, 0.0, -GEAR]])
    assert not landed(z, z, np.zeros((1, 3)), np.zeros((1, 3)), GEAR, pid.land_height_m)[0]


def test_a_steady_final_descent_is_not_probed_until_the_target_sinks_below_the_ground():
    """No impact (a soft touchdown): no probe on the way down, one once the target is below the ground."""
    td = Touchdown(HOVER, GEAR)
    down = [(4.0 - 0.004 * k, 4.0 - 0.004 * k) for k in range(1000)]  # 4 m at 0.4 m/s
    heights = [(10.0, 10.0)] * 20 + down + [(0.0, -0.003 * k) for k in range(400)]
    v = _fly(td, heights, lambda k, p: 0.5 if p and k < 1020 else 1.0)
    first = v.index(LandVerdict.PROBING)
    assert first >= 1020 and LandVerdict.LANDED in v and td.info()["probes_airborne"] == 0
