"""Barometer and range-finder models (st3m.sim.altsensors): known answers and bad parameters."""

from __future__ import annotations

import math

import numpy as np
import pytest

from st3m.errors import St3mError
from st3m.sim.altsensors import (
    BaroModel,
    BaroParams,
    RangefinderModel,
    RangefinderParams,
    baro_offset_step,
    baro_read,
    range_read,
)


def test_baro_reads_altitude_up_plus_offset():
    p = BaroParams(noise_m=0.0)
    out = baro_read(np.array([0.0, -10.0, -2.5]), np.array([1.0, -0.5, 0.0]), np.zeros(3), p)
    np.testing.assert_allclose(out, [1.0, 9.5, 2.5])


def test_baro_noise_and_random_walk_have_their_sigma():
    p = BaroParams(noise_m=0.2, offset_rw_m_sqrt_s=0.01)
    rng = np.random.default_rng(0)
    n = 200_000
    noise = baro_read(np.zeros(n), np.zeros(n), rng.normal(size=n), p)
    assert noise.std() == pytest.approx(0.2, rel=0.01)
    # 100 s of random walk in 1 s steps: sigma 0.01 * sqrt(100) = 0.1 m
    off = np.zeros(20_000)
    for _ in range(100):
        off = baro_offset_step(off, 1.0, p, rng.normal(size=off.shape))
    assert off.std() == pytest.approx(0.1, rel=0.03)


def test_baro_ground_effect_reads_low_near_ground_only_when_thrusting():
    p = BaroParams(noise_m=0.0, ge_amp_m=0.4, ge_height_m=0.5)
    pd = np.array([0.0, -0.25, -0.5, -3.0])
    np.testing.assert_allclose(baro_read(pd, np.zeros(4), np.zeros(4), p), [-0.4, 0.05, 0.5, 3.0])
    np.testing.assert_allclose(baro_read(pd, np.zeros(4), np.zeros(4), p, thrusting=False), [0, 0.25, 0.5, 3])


def test_baro_model_walks_and_refuses_time_going_back():
    m = BaroModel(BaroParams(), 4, np.random.default_rng(1))
    a = m.read(0.0, np.full(4, -5.0))
    assert a.shape == (4,)
    m.read(1.0, np.full(4, -5.0))
    with pytest.raises(St3mError, match="time went back"):
        m.read(0.5, np.full(4, -5.0))


def test_range_geometry_slant_over_cos_tilt():
    p = RangefinderParams(noise_m=0.0, noise_frac=0.0, mount_m=0.05)
    c30 = math.cos(math.radians(25.0))
    r, ok = range_read(np.array([0.0, -1.95, -1.95]), np.array([1.0, 1.0, c30]), np.zeros(3), p)
    np.testing.assert_allclose(r, [0.05, 2.0, 2.0 / c30])
    assert ok.all()


def test_range_invalid_beyond_max_range_at_large_tilt_and_below_ground():
    p = RangefinderParams(noise_m=0.0, noise_frac=0.0, mount_m=0.0)
    pd = np.array([-4.5, -1.0, -1.0, 0.5, -1.0, -3.9])
    c = np.array([1.0, math.cos(math.radians(40.0)), -1.0, 1.0, 1.0, math.cos(math.radians(20.0))])
    r, ok = range_read(pd, c, np.zeros(6), p)
    assert ok.tolist() == [False, False, False, False, True, False]  # last: 3.9 / cos 20 = 4.15 m > 4
    assert np.isnan(r[~ok]).all() and r[4] == 1.0


def test_range_noise_sigma():
    p = RangefinderParams(noise_m=0.02, noise_frac=0.005)
    n = 100_000
    r, ok = RangefinderModel(p, n, np.random.default_rng(2)).read(np.full(n, -1.95), np.ones(n))
    assert ok.all()
    assert r.mean() == pytest.approx(2.0, abs=1e-3)
    assert r.std() == pytest.approx(0.03, rel=0.02)


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: BaroParams(noise_m=-0.1), "noise_m"),
        (lambda: BaroParams(rate_hz=0.1), "rate_hz"),
        (lambda: BaroParams(offset0_m=math.nan), "offset0_m"),
        (lambda: RangefinderParams(range_max_m=0.01), "range_max_m"),
        (lambda: RangefinderParams(tilt_max_rad=2.0), "tilt_max_rad"),
    ],
)
def test_bad_parameters_are_refused(make, match):
    with pytest.raises(St3mError, match=match):
        make()
