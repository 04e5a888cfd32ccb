"""st3m bench nav: known NIS bounds, bad input, and a short run whose figures are sane."""

from __future__ import annotations

import pytest

from st3m.cli.bench_nav_cmd import bench_nav, chi2_mean_bounds
from st3m.errors import St3mError


def test_chi2_mean_bounds_known_answers():
    lo, hi = chi2_mean_bounds(3, 100)  # exact: chi2.ppf([.025, .975], 300) / 100 = 2.539, 3.499
    assert lo == pytest.approx(2.539, abs=0.01)
    assert hi == pytest.approx(3.499, abs=0.01)


def test_bad_preset_and_seeds_refused():
    with pytest.raises(St3mError, match="unknown position-source preset"):
        bench_nav(["loran"])
    with pytest.raises(St3mError, match="--seeds"):
        bench_nav(["gps"], seeds=0)


@pytest.mark.slow
def test_mocap_bench_tracks_the_truth():
    r = bench_nav(["mocap"])["presets"]["mocap"]
    assert r["pos_rms_m"] < 0.02
    assert r["resets"] == 0 and r["late"] == 0
    assert r["tilt_rms_deg"] < 1.0 and r["tilt_rms_deg"] <= r["att_rms_deg"]
