"""Position-source presets: rate, delay, correlated error, dropouts; pure and seeded."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from st3m.errors import St3mError
from st3m.paths import REPO_ROOT
from st3m.simdevice.source_quality import PRESETS, SourceQuality, impair_source, preset


def _static(seconds):
    t = np.arange(0.0, seconds, 0.001)
    return t, np.zeros((len(t), 3)), np.zeros((len(t), 3))


def test_same_seed_same_samples_and_rate_and_delay():
    t, p, v = _static(20.0)
    a = impair_source(t, p, v, preset("gps"), seed=4)
    b = impair_source(t, p, v, preset("gps"), seed=4)
    c = impair_source(t, p, v, preset("gps"), seed=5)
    assert [s.pos_ned.tolist() for s in a] == [s.pos_ned.tolist() for s in b]
    assert [s.pos_ned.tolist() for s in a] != [s.pos_ned.tolist() for s in c]
    dts = np.diff([s.t_meas_s for s in a])
    assert np.min(dts) == pytest.approx(0.1)
    assert all(s.t_arrival_s - s.t_meas_s == pytest.approx(0.1) for s in a)


def test_gps_error_is_correlated_with_the_stated_sigma():
    t, p, v = _static(2000.0)
    q = dataclasses.replace(preset("gps"), dropout_rate_hz=0.0)
    s = impair_source(t, p, v, q, seed=1)
    e = np.array([x.pos_ned for x in s])
    assert np.std(e[:, 0]) == pytest.approx(0.5, rel=0.15)
    assert np.std(e[:, 2]) == pytest.approx(0.8, rel=0.15)
    # lag-1 s autocorrelation of a 5 s Gauss-Markov process: exp(-1/5) = 0.82
    x = e[:, 0] - e[:, 0].mean()
    r = float(np.dot(x[:-10], x[10:]) / np.dot(x, x))
    assert r == pytest.approx(np.exp(-0.2), abs=0.06)
    ev = np.array([x.vel_ned for x in s])
    assert np.std(ev) == pytest.approx(0.1, rel=0.05)


def test_mocap_is_white_fast_and_has_occlusions():
    t, p, v = _static(100.0)
    s = impair_source(t, p, v, preset("mocap"), seed=2)
    e = np.array([x.pos_ned for x in s])
    assert np.std(e) == pytest.approx(0.005, rel=0.1)
    x = e[:, 0] - e[:, 0].mean()
    assert abs(float(np.dot(x[:-1], x[1:]) / np.dot(x, x))) < 0.1
    n_full = 100.0 * 120
    assert 0.9 * n_full < len(s) < n_full  # a few occlusions (0.1/s of 0.2 s: ~2 %)
    gaps = np.diff([x.t_meas_s for x in s])
    assert gaps.max() > 0.05


def test_presets_documented_and_bad_quality_refused():
    doc = (REPO_ROOT / "docs" / "position-source.md").read_text()
    for name in PRESETS:
        assert f"`{name}`" in doc
    with pytest.raises(St3mError, match="unknown position-source preset"):
        preset("galileo")
    with pytest.raises(St3mError, match="rate_hz"):
        SourceQuality("x", 0.0, 0.1, 1, 1, 0, 0.1)
    with pytest.raises(St3mError, match="horizon"):
        SourceQuality("x", 10.0, 0.5, 1, 1, 0, 0.1)
    with pytest.raises(St3mError, match="K >= 2"):
        impair_source(np.zeros(1), np.zeros((1, 3)), np.zeros((1, 3)), preset("gps"), 0)
