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


def _nis_of(corr: bool, seeds=(0, 1)) -> tuple[float, tuple[float, float]]:
    """Mean NIS of a GPS-class source over 40 s of the transition (pooled over seeds) and its band."""
    import numpy as np

    from st3m.cli.bench_nav_cmd import _fly_preset, nav_config
    from st3m.nav.synth import imu_samples, kinematic_truth
    from st3m.planning.trajectories import builtin
    from st3m.sim.params import Imu
    from st3m.simdevice.source_quality import SourceQuality

    # a GPS-class source with no dropouts: Gauss-Markov 0.5 / 0.8 m over 5 s, 10 Hz, 100 ms old
    q = SourceQuality("gm", rate_hz=10.0, delay_s=0.1, sigma_h_m=0.5, sigma_v_m=0.8, corr_time_s=5.0,
                      sigma_vel_m_s=0.1)  # fmt: skip
    imu = Imu(accel_noise_m_s2=0.05, gyro_noise_rad_s=0.005, accel_bias_m_s2=0.1, gyro_bias_rad_s=0.01)
    truth = kinematic_truth(builtin("transition"), t_end=40.0)
    tot, n = 0.0, 0
    for seed in seeds:
        accel, gyro, _, _ = imu_samples(truth, imu, np.random.default_rng(seed))
        r = _fly_preset(truth, accel, gyro, q, seed, 2.0, corr=corr, cfg=nav_config(imu))
        tot += r["nis_mean"] * r["nis_n"]
        n += r["nis_n"]
    return tot / n, chi2_mean_bounds(3, n)


def test_correlated_source_nis_in_band_with_the_bias_state_and_not_without():
    nis, (lo, hi) = _nis_of(corr=True)
    assert lo <= nis <= hi, (nis, lo, hi)
    nis_w, (lo, _) = _nis_of(corr=False)
    assert nis_w < 0.75 * lo, (nis_w, lo)  # fused as white, the innovations are far smaller than predicted


def test_bad_imu_noise_model_refused():
    with pytest.raises(St3mError, match="--imu-noise"):
        bench_nav(["gps"], imu_noise="datasheet")
