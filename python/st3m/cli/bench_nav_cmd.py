"""``st3m bench nav``: the navigation filter's estimation errors on each position-source preset.

The ``transition`` reference is flown kinematically (:mod:`st3m.nav.synth`:
the truth is the integral of the reference's acceleration, the attitude a
multirotor needs for it), read by the vehicle file's IMU at 1 kHz, and its
position and velocity impaired by each preset
(:mod:`st3m.simdevice.source_quality`). The C filter (``st3m_nav`` from the
host library) predicts with every IMU sample and is given each source sample
when it arrives, with its true measurement time, the preset's σ and its
correlation time (the filter's Gauss-Markov bias state; ``--white`` fuses it
as white instead, to show what that costs). Its IMU noise densities are the
vehicle file's ``[imu]`` ones (``--imu-noise vehicle``, the truth this bench
draws: a consistency test asks whether the filter is right when its models
are) or the firmware's defaults (``--imu-noise default``, with the margin for
vibration the ground station flies with). A trajectory that starts on the
ground rests there first: the ground station's gyro rest calibration
(:func:`st3m.nav.calib.rest_gyro_bias`) is emulated with the gyro samples of
that rest (the truth still), as if taken before t = 0: their mean is taken
off every gyro sample and the filter starts with the calibration's gyro-bias
sigma (``--no-calib``: neither). Errors
are those of the filter's current output against the truth, every 10 ms,
from ``--skip`` seconds on; NIS is that of every position sample the filter
tested, against the 95 % two-sided bounds of a mean of chi-square(3) values.

Height (``height`` of each preset): the vertical error with the position
source alone (``none``), with a barometer (``baro``) and with a barometer and
a downward range finder (``baro_range``), the sensors modelled by
:mod:`st3m.sim.altsensors` (BMP388 class at 25 Hz, VL53L1X class at 30 Hz,
their own seeds). ``none`` is the filter as the rest of this bench runs it.
With a baro, while a trajectory that starts on the ground rests there (its
first second), the filter is also told the height (0 m, 2 cm, at 10 Hz), as
the ground station does (:class:`st3m.link.navstate.GroundNav`: the vehicle
rests at the take-off point before it arms). ``v_rms_m`` is the RMS
vertical error from ``--skip`` on, ``v_land_rms_m`` that of the last 5 s (the
landing), ``v_max_m`` the largest.
"""

from __future__ import annotations

import math
from typing import Annotated

import numpy as np
import typer

from st3m.cli.common import JsonOpt, console, print_json

__all__ = ["bench_nav", "chi2_mean_bounds", "nav"]


def chi2_mean_bounds(dof: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % two-sided bounds of the mean of n chi-square(dof) values (Wilson-Hilferty)."""
    if n <= 0:
        return (math.nan, math.nan)
    k = dof * n
    c = 2.0 / (9.0 * k)
    lo = k * (1.0 - c - z * math.sqrt(c)) ** 3 / n
    hi = k * (1.0 - c + z * math.sqrt(c)) ** 3 / n
    return (lo, hi)


def _down(q) -> np.ndarray:
    """Body z axis in NED of q = (w, x, y, z)."""
    w, x, y, z = q
    return np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])


def _yaw(q) -> float:
    w, x, y, z = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


_HEIGHT_VARIANTS = {"none": (False, False), "baro": (True, False), "baro_range": (True, True)}


def _height_events(truth, seed, baro: bool, rng_on: bool, on_ground: bool) -> dict[int, list]:
    """IMU index -> [(kind, value, sigma)]: the height samples of a variant (module docstring)."""
    from st3m.sim.altsensors import BaroModel, BaroParams, RangefinderModel, RangefinderParams

    ev: dict[int, list] = {}
    K = len(truth.t) - 1
    if on_ground and baro:
        for k in range(99, min(1000, K), 100):
            ev.setdefault(k, []).append(("height", 0.0, 0.02))
    if baro:
        bp = BaroParams()
        bm = BaroModel(bp, 1, np.random.default_rng(seed + 2000))
        step = int(round(1000 / bp.rate_hz))
        for k in range(step - 1, K, step):
            z = float(bm.read(truth.t[k + 1], truth.pos[k + 1 : k + 2, 2])[0])
            ev.setdefault(k, []).append(("baro", z, bp.noise_m))
    if rng_on:
        rp = RangefinderParams()
        rm = RangefinderModel(rp, 1, np.random.default_rng(seed + 3000))
        step = int(round(1000 / rp.rate_hz))
        for k in range(step - 1, K, step):
            q = truth.q[k + 1]
            c = 1 - 2 * (q[1] ** 2 + q[2] ** 2)
            r, ok = rm.read(truth.pos[k + 1 : k + 2, 2], np.array([c]))
            if ok[0]:
                sig = rp.noise_m + rp.noise_frac * float(r[0])
                ev.setdefault(k, []).append(("range", float(r[0]), sig))
    return ev


def nav_config(imu, imu_noise: str = "vehicle"):
    """The filter's configuration: the C defaults, with the IMU noise densities of ``imu``
    (an :class:`st3m.sim.params.Imu`, per-sample sigmas at 100 Hz) when ``imu_noise`` is
    ``"vehicle"``; ``"default"`` keeps the firmware's (with its margin)."""
    from st3m.errors import St3mError
    from st3m.nav.cbind import c_default_config

    cfg = c_default_config()
    if imu_noise == "default":
        return cfg
    if imu_noise != "vehicle":
        raise St3mError(f"--imu-noise must be 'vehicle' or 'default', got {imu_noise!r}")
    return cfg.with_(acc_noise=imu.accel_noise_m_s2 / 10.0, gyro_noise=imu.gyro_noise_rad_s / 10.0)


def _rest_calibration(truth, gyro, cfg, on_ground: bool):
    """(gyro less the rest calibration's bias, cfg with its sigma): the samples while the truth is
    still at the start (at least 0.5 s of them), on a trajectory that starts on the ground."""
    from st3m.nav.calib import rest_gyro_bias

    if not on_ground:
        return gyro, cfg
    moving = np.linalg.norm(truth.vel, axis=1) > 1e-9
    n = int(np.argmax(moving)) if moving.any() else len(truth.t)
    if n < int(0.5 * truth.rate_hz):
        return gyro, cfg
    off, sig = rest_gyro_bias(gyro[:n])
    return gyro - off, cfg.with_(sigma_gyro_bias0=min(cfg.sigma_gyro_bias0, sig))


def _fly_preset(truth, accel, gyro, quality, seed, skip_s, heights=None, corr: bool = True, cfg=None):
    from st3m.nav.cbind import CNav
    from st3m.simdevice.source_quality import impair_source

    nav = CNav(cfg)
    heights = heights or {}
    fuse_h = {"height": nav.fuse_height, "baro": nav.fuse_baro, "range": nav.fuse_range}
    evz: list[float] = []
    samples = impair_source(truth.t, truth.pos, truth.vel, quality, seed=seed + 1000)
    k_arr = [int(math.ceil(s.t_arrival_s * 1000.0 - 1e-6)) - 1 for s in samples]
    nis: list[float] = []
    seen = 0
    ep, ev, ea, te, et, ey = [], [], [], [], [], []
    j = 0
    K = len(truth.t) - 1
    for k in range(K):
        nav.predict(accel[k], gyro[k], 0.001)
        now_us = (k + 1) * 1000
        while j < len(samples) and k_arr[j] <= k:
            s = samples[j]
            tm = int(round(s.t_meas_s * 1e6))
            sp = (s.sigma_h_m, s.sigma_h_m, s.sigma_v_m)
            nav.fuse_pos(s.pos_ned, sp, tm, now_us, s.corr_time_s if corr else 0.0)
            nav.fuse_vel(s.vel_ned, (s.sigma_vel_m_s,) * 3, tm, now_us)
            j += 1
        for kind, z, sig in heights.get(k, ()):
            fuse_h[kind](z, sig, now_us, now_us)
        if k % 10 == 9:
            d = nav.diag()
            tested = d["fused_pos"] + d["rej_pos"]
            if tested > seen:
                if seen > 0:  # the first sample sets the position, no NIS
                    nis.append(d["nis_pos"])
                seen = tested
            if (k + 1) * 0.001 >= skip_s:
                p, v, q = nav.output()
                qt = truth.q[k + 1]
                ep.append(np.sum((p - truth.pos[k + 1]) ** 2))
                evz.append(float(p[2] - truth.pos[k + 1, 2]))
                ev.append(np.sum((v - truth.vel[k + 1]) ** 2))
                dot = min(1.0, abs(float(np.dot(q, qt))))
                ea.append(2.0 * math.acos(dot))
                te.append((k + 1) * 0.001)
                zb, zt = _down(q), _down(qt)  # tilt: angle between the body z axes
                et.append(math.acos(max(-1.0, min(1.0, float(np.dot(zb, zt))))))
                ey.append(abs((_yaw(q) - _yaw(qt) + math.pi) % (2 * math.pi) - math.pi))
    d = nav.diag()
    ea_deg = np.degrees(np.array(ea))
    vz = np.array(evz)
    n_land = min(len(vz), 500)
    return {
        "v_rms_m": float(np.sqrt(np.mean(vz**2))),
        "v_land_rms_m": float(np.sqrt(np.mean(vz[-n_land:] ** 2))),
        "v_max_m": float(np.max(np.abs(vz))),
        "fused_baro": d["fused_baro"],
        "fused_rng": d["fused_rng"],
        "rng_resets": d["rng_resets"],
        "pos_rms_m": float(np.sqrt(np.mean(ep))),
        "vel_rms_m_s": float(np.sqrt(np.mean(ev))),
        "att_rms_deg": float(np.sqrt(np.mean(ea_deg**2))),
        "att_max_deg": float(ea_deg.max()),
        "att_max_at_s": float(te[int(np.argmax(ea_deg))]),
        "tilt_rms_deg": float(np.degrees(np.sqrt(np.mean(np.square(et))))),
        "tilt_max_deg": float(np.degrees(np.max(et))),
        "yaw_rms_deg": float(np.degrees(np.sqrt(np.mean(np.square(ey))))),
        "nis_mean": float(np.mean(nis)) if nis else math.nan,
        "nis_n": len(nis),
        "samples": len(samples),
        "rejected_pos": d["rej_pos"],
        "rejected_vel": d["rej_vel"],
        "late": d["late"],
        "resets": d["resets"],
    }


def bench_nav(
    presets: list[str],
    seeds: int = 1,
    trajectory: str = "transition",
    skip_s: float = 2.0,
    corr: bool = True,
    imu_noise: str = "vehicle",
    calib: bool = True,
) -> dict:
    """Per preset: RMS errors and NIS consistency, averaged over ``seeds`` seeds (see module docstring).

    ``corr``: fuse each sample with its source's correlation time (False: as white);
    ``imu_noise``: the filter's IMU noise model, ``"vehicle"`` or ``"default"`` (:func:`nav_config`);
    ``calib``: the gyro rest calibration on a trajectory that starts on the ground (module docstring).
    """
    from st3m.errors import St3mError
    from st3m.nav.synth import imu_samples, kinematic_truth
    from st3m.planning.trajectories import load_trajectory
    from st3m.sim.params import load_vehicle
    from st3m.simdevice.source_quality import preset

    if seeds < 1:
        raise St3mError(f"--seeds must be >= 1, got {seeds}")
    qualities = [preset(p) for p in presets]
    veh = load_vehicle()
    traj = load_trajectory(trajectory)
    truth = kinematic_truth(traj)
    cfg = nav_config(veh.imu, imu_noise)
    out = {
        "corr": corr,
        "imu_noise": imu_noise,
        "calib": calib,
        "trajectory": trajectory,
        "imu_rate_hz": 1000,
        "skip_s": skip_s,
        "seeds": seeds,
        "imu": {k: getattr(veh.imu, k) for k in veh.imu.__dataclass_fields__},
        "presets": {},
    }
    for q in qualities:
        runs = []
        height: dict[str, dict] = {}
        for seed in range(seeds):
            accel, gyro, _, _ = imu_samples(truth, veh.imu, np.random.default_rng(seed))
            cfg_s = cfg
            if calib:
                gyro, cfg_s = _rest_calibration(truth, gyro, cfg, traj.start_on_ground)
            for name, (baro, rng_on) in _HEIGHT_VARIANTS.items():
                ev = _height_events(truth, seed, baro, rng_on, traj.start_on_ground)
                r = _fly_preset(truth, accel, gyro, q, seed, skip_s, ev, corr=corr, cfg=cfg_s)
                if name == "none":
                    runs.append(r)
                h = height.setdefault(name, {"v_rms_m": [], "v_land_rms_m": [], "v_max_m": []})
                for key in h:
                    h[key].append(r[key])
        agg = {k: float(np.mean([r[k] for r in runs])) for k in runs[0]}
        agg["height"] = {
            name: {k: float(np.max(v) if k == "v_max_m" else np.mean(v)) for k, v in h.items()}
            for name, h in height.items()
        }
        agg["att_max_deg"] = float(max(r["att_max_deg"] for r in runs))
        agg["tilt_max_deg"] = float(max(r["tilt_max_deg"] for r in runs))
        n = int(sum(r["nis_n"] for r in runs))
        lo, hi = chi2_mean_bounds(3, n)
        nis_all = float(np.sum([r["nis_mean"] * r["nis_n"] for r in runs]) / n) if n else math.nan
        agg.update(
            nis_mean=nis_all,
            nis_n=n,
            nis_bounds_95=[lo, hi],
            nis_consistent=bool(lo <= nis_all <= hi),
            nis_verdict="pass" if lo <= nis_all <= hi else "fail",
            source={k: getattr(q, k) for k in q.__dataclass_fields__},
        )
        agg["per_seed"] = runs
        out["presets"][q.name] = agg
    return out


def nav(
    json: JsonOpt = False,
    preset_names: Annotated[
        list[str] | None, typer.Option("--preset", help="Source preset (repeatable): gps, rtk, mocap.")
    ] = None,
    seeds: Annotated[int, typer.Option("--seeds", help="Seeds per preset (IMU noise and source).")] = 1,
    trajectory: Annotated[
        str, typer.Option("--trajectory", help="Reference flown kinematically.")
    ] = "transition",
    white: Annotated[
        bool, typer.Option("--white", help="Fuse every source as white (no correlated-error state).")
    ] = False,
    imu_noise: Annotated[
        str, typer.Option("--imu-noise", help="Filter IMU noise: vehicle ([imu], the truth) or default.")
    ] = "vehicle",
    no_calib: Annotated[
        bool, typer.Option("--no-calib", help="No gyro rest calibration before the start.")
    ] = False,
) -> None:
    """The C navigation filter on each position-source preset: RMS errors and NIS consistency."""
    res = bench_nav(
        preset_names or ["gps", "rtk", "mocap"],
        seeds=seeds,
        trajectory=trajectory,
        corr=not white,
        imu_noise=imu_noise,
        calib=not no_calib,
    )
    if json:
        print_json(res)
        return
    c = console()
    c.print(f"st3m bench nav: {res['trajectory']} flown kinematically, IMU 1 kHz (vehicle [imu]), "
            f"{res['seeds']} seed(s), errors from t = {res['skip_s']:.0f} s, "
            f"{'correlated error modelled' if res['corr'] else 'fused as white'}, "
            f"filter IMU noise {res['imu_noise']}, "
            f"{'gyro rest calibration' if res['calib'] else 'no calibration'}")  # fmt: skip
    c.print(f"{'preset':8s} {'pos RMS m':>10s} {'vel RMS m/s':>12s} {'att RMS deg':>12s} "
            f"{'att max deg':>12s} {'tilt RMS/max':>13s} {'yaw RMS':>8s} "
            f"{'mean NIS':>9s} {'95% bounds':>14s}  rejected pos/vel")  # fmt: skip
    for name, r in res["presets"].items():
        lo, hi = r["nis_bounds_95"]
        flag = "pass" if r["nis_consistent"] else "FAIL"
        c.print(f"{name:8s} {r['pos_rms_m']:10.3f} {r['vel_rms_m_s']:12.3f} {r['att_rms_deg']:12.2f} "
                f"{r['att_max_deg']:12.2f} {r['tilt_rms_deg']:6.2f}/{r['tilt_max_deg']:6.2f} "
                f"{r['yaw_rms_deg']:8.2f} {r['nis_mean']:9.2f} [{lo:5.2f}, {hi:5.2f}] {flag:12s} "
                f"{r['rejected_pos']:.0f}/{r['rejected_vel']:.0f}")  # fmt: skip
    c.print("vertical error, m (RMS from the skip / RMS of the last 5 s / max): ")
    for name, r in res["presets"].items():
        cells = [f"{v}: {h['v_rms_m']:.3f}/{h['v_land_rms_m']:.3f}/{h['v_max_m']:.2f}"
                 for v, h in r["height"].items()]  # fmt: skip
        c.print(f"{name:8s} " + "   ".join(cells))
