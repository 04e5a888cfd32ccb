"""st3m_nav (C, through the host library) against its float64 reference (st3m.nav.reference)."""

from __future__ import annotations

import numpy as np
import pytest

from st3m.errors import St3mError
from st3m.nav.cbind import CNav, c_default_config
from st3m.nav.reference import NavConfig, NavReference
from st3m.nav.synth import imu_samples, kinematic_truth
from st3m.planning.trajectories import builtin
from st3m.sim.params import Imu

# C (float32) vs reference (float64) on the recorded run below (its vertical sigma, 0.25 m, is
# scaled once the baro is set), 12 s with the
# take-off and the hover: the tolerances are float32 rounding accumulated
# over 1200 slots (measured: 3e-6 m, 6e-6 in q); an algorithm difference shows as
# metres and degrees (a flipped sign in one Jacobian block: 330 m).
TOL_POS_M = 1e-4
TOL_VEL_M_S = 1e-4
TOL_QUAT = 1e-4
TOL_BIAS = 1e-4


def _recorded_run(seconds=12.0, seed=3):
    truth = kinematic_truth(builtin("transition"), t_end=seconds)
    imu = Imu(accel_noise_m_s2=0.05, gyro_noise_rad_s=0.005, accel_bias_m_s2=0.1, gyro_bias_rad_s=0.01)
    rng = np.random.default_rng(seed)
    accel, gyro, _, _ = imu_samples(truth, imu, rng)
    events = []  # (k, kind, z, sigma, t_meas_us, now_us): 10 Hz, 100 ms old, 0.1 m / 0.05 m/s noise
    for k in range(len(truth.t)):
        now_us = (k + 1) * 1000
        if now_us % 100_000 == 0 and now_us > 100_000:
            km = k - 100
            tm = (km + 1) * 1000
            events.append((k, 0, truth.pos[km] + rng.normal(size=3) * 0.1, [0.1, 0.1, 0.25], tm, now_us))
            events.append((k, 1, truth.vel[km] + rng.normal(size=3) * 0.05, [0.1] * 3, tm, now_us))
    events.append((5000, 0, truth.pos[4900] + [30.0, 0.0, 0.0], [0.1, 0.1, 0.15], 4901_000, 5001_000))
    # height sensors: the resting height for the first second (the first, before any position,
    # is refused), a baro (25 Hz, 3 m offset, one 5 m outlier) and the range finder (every 33 ms,
    # 2 cm) wherever it reads, all fresh
    for k in range(len(truth.t)):
        now_us = (k + 1) * 1000
        if k < 1000 and k % 100 == 99:
            events.append((k, 4, 0.0, 0.02, now_us, now_us))
        if k % 40 == 39:
            z = -truth.pos[k, 2] + 3.0 + rng.normal() * 0.15 + (5.0 if k == 6039 else 0.0)
            events.append((k, 2, z, 0.15, now_us, now_us))
        c = float(1 - 2 * (truth.q[k, 1] ** 2 + truth.q[k, 2] ** 2))
        r = (-truth.pos[k, 2] + 0.05) / c
        if k % 33 == 32 and r < 4.0:
            events.append((k, 3, r + rng.normal() * 0.02, 0.02, now_us, now_us))
    return truth, accel, gyro, events


def _fly(nav, accel, gyro, events, record_every=500):
    by_k = {}
    for e in events:
        by_k.setdefault(e[0], []).append(e)
    states = []
    for k in range(len(accel)):
        nav.predict(accel[k], gyro[k], 0.001)
        for _, kind, z, s, tm, now, *tau in by_k.get(k, []):
            fuse = (nav.fuse_pos, nav.fuse_vel, nav.fuse_baro, nav.fuse_range, nav.fuse_height)[kind]
            fuse(z, s, tm, now, *tau)
        if k % record_every == record_every - 1:
            states.append((nav.state(), nav.output()))
    return states


def test_default_configs_agree():
    c = c_default_config()
    r = NavConfig()
    for name in r.__dataclass_fields__:
        assert getattr(c, name) == pytest.approx(getattr(r, name), rel=1e-6), name


def test_c_and_reference_agree_on_recorded_run():
    truth, accel, gyro, events = _recorded_run()
    cfg = c_default_config()
    c_nav, r_nav = CNav(cfg), NavReference(cfg)
    sc = _fly(c_nav, accel, gyro, events)
    sr = _fly(r_nav, accel, gyro, events)
    for (xc, oc), (xr, orr) in zip(sc, sr, strict=True):
        np.testing.assert_allclose(xc[0:3], xr[0:3], atol=TOL_POS_M)
        np.testing.assert_allclose(xc[3:6], xr[3:6], atol=TOL_VEL_M_S)
        np.testing.assert_allclose(xc[6:10], xr[6:10], atol=TOL_QUAT)
        np.testing.assert_allclose(xc[10:16], xr[10:16], atol=TOL_BIAS)
        np.testing.assert_allclose(xc[16], xr[16], atol=TOL_POS_M)
        np.testing.assert_allclose(oc[0], orr[0], atol=TOL_POS_M)
    d = c_nav.diag()
    assert d["rej_pos"] == r_nav.counts["rej_pos"] >= 1  # the 30 m outlier
    assert d["fused_pos"] == r_nav.counts["fused_pos"]
    assert d["fused_vel"] == r_nav.counts["fused_vel"]
    assert d["late"] == 0 and d["resets"] == 0 and d["full"] == 0
    for name in ("fused_baro", "rej_baro", "fused_rng", "rej_rng", "rng_resets", "fused_hgt", "rej_hgt"):
        assert d[name] == r_nav.counts[name], name
    assert (
        d["rej_baro"] >= 1
        and d["fused_baro"] > 250
        and d["fused_rng"] > 20
        and d["fused_hgt"] == 9
        and d["rej_hgt"] == 1
    )
    assert d["baro_valid"] == 1 and abs(c_nav.state()[16] - 3.0) < 0.3
    np.testing.assert_allclose(c_nav.covariance(), r_nav.P, atol=1e-5, rtol=1e-3)
    # and the filter is right, not only consistent with itself
    p, _, _ = c_nav.output()
    assert np.linalg.norm(p - truth.pos[-1]) < 0.3


def _correlated_run(seconds=12.0, seed=5):
    """A GPS-like source: Gauss-Markov error (0.5 / 0.8 m, tau 5 s) at 10 Hz, 100 ms old, fused
    with its correlation time until 8 s, then as white (the bias state off) and at 10 s on again,
    with a baro (25 Hz, 2 m offset)."""
    truth = kinematic_truth(builtin("transition"), t_end=seconds)
    imu = Imu(accel_noise_m_s2=0.05, gyro_noise_rad_s=0.005, accel_bias_m_s2=0.1, gyro_bias_rad_s=0.01)
    rng = np.random.default_rng(seed)
    accel, gyro, _, _ = imu_samples(truth, imu, rng)
    sig = np.array([0.5, 0.5, 0.8])
    phi = np.exp(-0.1 / 5.0)
    e = rng.normal(size=3) * sig
    events = []
    for k in range(len(truth.t)):
        now_us = (k + 1) * 1000
        if now_us % 100_000 == 0 and now_us > 100_000:
            km = k - 100
            tm = (km + 1) * 1000
            e = phi * e + np.sqrt(1 - phi * phi) * sig * rng.normal(size=3)
            tau = 0.0 if 8000 <= k < 10000 else 5.0
            events.append((k, 0, truth.pos[km] + e, list(sig), tm, now_us, tau))
            events.append((k, 1, truth.vel[km] + rng.normal(size=3) * 0.1, [0.1] * 3, tm, now_us))
        if k % 40 == 39:
            events.append((k, 2, -truth.pos[k, 2] + 2.0 + rng.normal() * 0.15, 0.15, now_us, now_us))
    return truth, accel, gyro, events


def test_c_and_reference_agree_with_a_correlated_source():
    truth, accel, gyro, events = _correlated_run()
    cfg = c_default_config()
    c_nav, r_nav = CNav(cfg), NavReference(cfg)
    sc = _fly(c_nav, accel, gyro, events, record_every=250)
    sr = _fly(r_nav, accel, gyro, events, record_every=250)
    biased = 0
    for (xc, oc), (xr, orr) in zip(sc, sr, strict=True):
        np.testing.assert_allclose(xc[0:6], xr[0:6], atol=TOL_POS_M)
        np.testing.assert_allclose(xc[6:10], xr[6:10], atol=TOL_QUAT)
        np.testing.assert_allclose(xc[10:16], xr[10:16], atol=TOL_BIAS)
        np.testing.assert_allclose(xc[16:20], xr[16:20], atol=TOL_POS_M)  # bb and the source's bias
        np.testing.assert_allclose(oc[0], orr[0], atol=TOL_POS_M)
        biased += bool(np.any(np.abs(xc[17:20]) > 0.05))
    assert biased >= 10  # the bias state carries metres-level GPS error, not zero
    assert np.all(c_nav.state()[17:20] != 0.0)  # on again after the white stretch
    d = c_nav.diag()
    for name in ("fused_pos", "rej_pos", "fused_vel", "fused_baro", "rej_baro"):
        assert d[name] == r_nav.counts[name], name
    np.testing.assert_allclose(c_nav.covariance(), r_nav.P, atol=1e-5, rtol=1e-3)
    # the bias and the position are anticorrelated: together they are what the source measures
    P = c_nav.covariance()
    assert P[0, 16] < 0 and P[2, 18] < 0


def test_correlation_time_refused_when_bad():
    for nav in (CNav(), NavReference()):
        for tau in (-1.0, np.nan, np.inf, 1e5):
            assert not nav.fuse_pos([0, 0, 0], [1.0, 1.0, 1.0], 0, 0, tau)
        bad = nav.diag()["bad_input"] if isinstance(nav, CNav) else nav.counts["bad_input"]
        assert bad == 4


def test_reference_refuses_bad_config_and_input():
    with pytest.raises(St3mError, match="acc_noise"):
        NavConfig(acc_noise=0.0)
    r = NavReference()
    assert not r.predict([np.nan, 0, 0], [0, 0, 0], 0.001)
    assert not r.fuse_pos([0, 0, 0], [0.0, 1, 1], 0, 0)
    assert r.counts["bad_input"] == 2


@pytest.mark.parametrize("make", [CNav, NavReference])
def test_velocity_samples_are_fused_at_their_time_under_acceleration(make):
    """At rest for 1 s, then 2 m/s^2 north, level; exact samples measured 5 ms after a slot boundary.

    The filter fuses them at the slot's end, where the velocity is already
    a * 5 ms = 0.01 m/s more: without the acceleration correction the
    estimate lags the truth by that much (measured: 0.0105 m/s; with it 0.0014)."""
    nav = make(c_default_config())
    g = 9.80665
    errs = []
    for k in range(5000):
        t_now = (k + 1) * 1e-3
        a = 2.0 if k >= 1000 else 0.0
        nav.predict([a, 0.0, -g], [0.0, 0.0, 0.0], 0.001)
        now = (k + 1) * 1000
        if now % 100_000 == 55_000:
            tm = now - 50_000  # 5 ms past a slot boundary
            t = max(tm * 1e-6 - 1.0, 0.0)
            nav.fuse_pos([t * t, 0.0, 0.0], [0.01] * 3, tm, now)
            nav.fuse_vel([2.0 * t, 0.0, 0.0], [0.005] * 3, tm, now)
        if t_now > 3.0 and k % 10 == 9:
            _, v, _ = nav.output()
            errs.append(v[0] - 2.0 * (t_now - 1.0))
    assert len(errs) > 150
    assert abs(np.mean(errs)) < 0.004, np.mean(errs)
