"""Pre-arm checks of the ground station: may this vehicle be armed for this trajectory, and if not, why.

One pure function, :func:`prearm_reasons`, of the newest TELEMETRY, the
newest position sample (and its age), the trajectory's start and the last
STATUS battery reading. It returns one :class:`Refusal` per failed check,
each a one-line reason that says how to fix it; an empty list means "may
arm". The supervisor arms only after the list has been empty for
``healthy_frames`` TELEMETRY frames in a row.

Checks (limits in :class:`PrearmLimits`):

* telemetry: a frame has arrived; the IMU fault flag is clear;
* attitude: the on-board quaternion is finite and of unit norm, within
  ``max_tilt_deg`` of level (an inverted vehicle is refused by name), body
  rates below ``max_rate_rad_s``;
* estimator converged: the on-board attitude's gravity direction agrees with
  the accelerometer's within ``max_estimator_err_deg`` (a filter still
  converging, or a vehicle being carried, disagrees);
* position: a sample exists, at most ``position_stale_s`` old (wall) and, when
  it carries the vehicle clock, at most ``position_stale_vehicle_us`` from the
  TELEMETRY instant;
* place: resting within ``start_radius_m`` of where the trajectory starts on
  the ground (its start point for a ground start, the ground below it for an
  air start);
* at rest: the position source's speed below ``max_speed_m_s``, the specific
  force within ``max_accel_dev_m_s2`` of g;
* battery: at least ``min_battery_mv`` when the vehicle reports one (STATUS
  ``battery_mv`` > 0; 0 means not measured).

:func:`link_reasons` adds the link's check: once ``min_rtt_samples`` round
trips are measured (:mod:`st3m.link.rtt`), the median must not exceed the
largest round trip the controller holds in the chosen mode (its
:class:`~st3m.control.latency.LatencyRange`, read from its gains file or
run_config.json). A controller without a latency range is not checked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from st3m.control.latency import LatencyRange
from st3m.errors import St3mError
from st3m.link.estimator import u32_diff_us
from st3m.link.position import PositionSample
from st3m.protocol.messages import TELEMETRY_FLAG_IMU_FAULT, Telemetry

__all__ = ["PrearmLimits", "Refusal", "prearm_reasons", "link_reasons", "arm_point"]

G = 9.80665


@dataclass(frozen=True)
class PrearmLimits:
    """Limits of the pre-arm checks (units in the names)."""

    max_tilt_deg: float = 15.0  # from level
    max_rate_rad_s: float = 0.2  # |gyro|: a vehicle at rest reads noise only (about 0.01 rad/s)
    max_estimator_err_deg: float = 5.0  # on-board attitude's "down" against the accelerometer's
    max_accel_dev_m_s2: float = 1.5  # | |accel| - g |: at rest the IMU reads gravity only
    position_stale_s: float = 0.5  # wall age of the newest sample
    position_stale_vehicle_us: int = 200_000  # or its distance from the TELEMETRY instant, vehicle clock
    start_radius_m: float = 1.0  # from where the trajectory starts on the ground
    max_speed_m_s: float = 0.3  # position source's speed
    min_battery_mv: int = 10_500  # when reported (3S at 3.5 V per cell)
    min_rtt_samples: int = 10  # round trips measured before the link's check decides
    check_latency: bool = True  # False: benchmarks that probe how much round trip a controller holds

    def __post_init__(self) -> None:
        for name in (
            "max_tilt_deg",
            "max_rate_rad_s",
            "max_estimator_err_deg",
            "max_accel_dev_m_s2",
            "position_stale_s",
            "position_stale_vehicle_us",
            "start_radius_m",
            "max_speed_m_s",
        ):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise St3mError(f"pre-arm limit {name} must be a finite number > 0, got {v!r}")
        if not (0 <= self.min_battery_mv <= 65535):
            raise St3mError(f"pre-arm min_battery_mv must be in 0..65535 mV, got {self.min_battery_mv!r}")


@dataclass(frozen=True)
class Refusal:
    """One failed check: a stable ``key`` (for tests and the log) and a one-line ``reason``."""

    key: str
    reason: str


def arm_point(start: np.ndarray, gear_height_m: float) -> np.ndarray:
    """(3,) m NED where a vehicle rests before flying a trajectory that starts at ``start``.

    On its gear at the start's north and east: a ground start's own point, the
    ground below an air start (the flight climbs there first).
    """
    return np.array([float(start[0]), float(start[1]), -float(gear_height_m)])


def _tilt_deg(q: tuple[float, float, float, float]) -> float:
    """Angle between the body z axis and down (deg): 0 level, 180 upside down."""
    q0, q1, q2, q3 = q
    r22 = 1.0 - 2.0 * (q1 * q1 + q2 * q2)
    return math.degrees(math.acos(max(-1.0, min(1.0, r22))))


def prearm_reasons(
    tel: Telemetry | None,
    sample: PositionSample | None,
    sample_age_s: float,
    start: np.ndarray,
    gear_height_m: float,
    battery_mv: int | None = None,
    limits: PrearmLimits | None = None,
    source: str = "the position source",
) -> list[Refusal]:
    """Every failed pre-arm check (see the module docstring); empty when the vehicle may arm.

    ``tel`` the newest TELEMETRY (None: none yet); ``sample`` the newest
    position sample (None: none yet) and ``sample_age_s`` its wall age (s);
    ``start`` (3,) m NED the trajectory's first point; ``gear_height_m`` the
    CG's height when resting on the gear; ``battery_mv`` the last STATUS
    reading (None or 0: not reported); ``source`` names the position source
    in the reasons.
    """
    lim = limits or PrearmLimits()
    out: list[Refusal] = []
    if tel is None:
        return [Refusal("telemetry", "no TELEMETRY yet: is the vehicle powered and the port right?")]
    if tel.flags & TELEMETRY_FLAG_IMU_FAULT:
        out.append(Refusal("imu", "the IMU reports a fault (TELEMETRY flag IMU_FAULT): check its wiring"))
    q = tel.quat
    n = math.sqrt(sum(x * x for x in q)) if all(map(math.isfinite, q)) else math.nan
    if not (abs(n - 1.0) < 0.05):
        out.append(Refusal("estimator", f"the on-board attitude is not a unit quaternion (|q| = {n:.3g})"))
    else:
        qn = tuple(x / n for x in q)
        tilt = _tilt_deg(qn)
        if tilt > 90.0:
            out.append(
                Refusal(
                    "attitude",
                    f"the vehicle is inverted ({tilt:.0f} deg from level): turn it upright on its gear",
                )
            )
        elif tilt > lim.max_tilt_deg:
            out.append(
                Refusal(
                    "attitude",
                    f"tilted {tilt:.1f} deg from level (limit {lim.max_tilt_deg:g} deg): "
                    "set it level on its gear",
                )
            )
        acc = np.asarray(tel.accel, dtype=np.float64)
        na = float(np.linalg.norm(acc)) if np.isfinite(acc).all() else math.nan
        if na > 0.5 * G:
            q0, q1, q2, q3 = qn
            # at rest the accelerometer reads -g along NED down, in body axes: -(R^T e_z)
            up_q = -np.array([2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1), 1 - 2 * (q1 * q1 + q2 * q2)])
            err = math.degrees(math.acos(max(-1.0, min(1.0, float(up_q @ acc) / na))))
            if err > lim.max_estimator_err_deg:
                out.append(
                    Refusal(
                        "estimator",
                        f"the on-board attitude estimate has not converged ({err:.1f} deg "
                        f"from the accelerometer's gravity, limit "
                        f"{lim.max_estimator_err_deg:g} deg): wait, keep it still",
                    )
                )
    gyro = np.asarray(tel.gyro, dtype=np.float64)
    rate = float(np.linalg.norm(gyro)) if np.isfinite(gyro).all() else math.inf
    if rate > lim.max_rate_rad_s:
        out.append(
            Refusal(
                "rates", f"rotating at {rate:.2f} rad/s (limit {lim.max_rate_rad_s:g} rad/s): keep it still"
            )
        )
    acc = np.asarray(tel.accel, dtype=np.float64)
    dev = abs(float(np.linalg.norm(acc)) - G) if np.isfinite(acc).all() else math.inf
    if dev > lim.max_accel_dev_m_s2:
        out.append(
            Refusal(
                "at_rest",
                f"the accelerometer reads {dev:.1f} m/s^2 off gravity "
                f"(limit {lim.max_accel_dev_m_s2:g}): the vehicle is not at rest",
            )
        )
    if sample is None:
        out.append(Refusal("position_missing", f"no position sample from {source} yet"))
        return out
    if not sample_age_s <= lim.position_stale_s:
        out.append(
            Refusal(
                "position_stale",
                f"the newest position sample is {sample_age_s:.2f} s old "
                f"(limit {lim.position_stale_s:g} s): is {source} sending?",
            )
        )
        return out
    if sample.vehicle_clock and sample.t_us is not None:
        lag = u32_diff_us(tel.time_us, sample.t_us)
        if abs(lag) > lim.position_stale_vehicle_us:
            out.append(
                Refusal(
                    "position_lag",
                    f"the position sample is {lag / 1e3:.0f} ms from the telemetry "
                    f"(vehicle clock, limit {lim.position_stale_vehicle_us / 1e3:g} ms)",
                )
            )
            return out
    home = arm_point(start, gear_height_m)
    d = float(np.linalg.norm(sample.pos - home))
    if d > lim.start_radius_m:
        where = "the trajectory's start" if start[2] >= -0.01 else "the ground below the trajectory's start"
        out.append(
            Refusal(
                "start",
                f"the vehicle is {d:.2f} m from {where} (limit {lim.start_radius_m:g} m, "
                f"at {home.round(2).tolist()}): carry it there, or raise --start-radius",
            )
        )
    speed = float(np.linalg.norm(sample.vel))
    if speed > lim.max_speed_m_s:
        out.append(
            Refusal(
                "at_rest",
                f"moving at {speed:.2f} m/s (limit {lim.max_speed_m_s:g} m/s): wait until it is at rest",
            )
        )
    if battery_mv is not None and 0 < battery_mv < lim.min_battery_mv:
        out.append(
            Refusal(
                "battery",
                f"battery at {battery_mv / 1e3:.2f} V (limit {lim.min_battery_mv / 1e3:.2f} V): "
                "charge or replace it",
            )
        )
    return out


def link_reasons(
    rtt_ms: float,
    rtt_jitter_ms: float,
    rtt_samples: int,
    latency: LatencyRange | None,
    mode: str,
    controller: str,
    limits: PrearmLimits | None = None,
) -> list[Refusal]:
    """The link's pre-arm check (module docstring): [] or one :class:`Refusal` saying what holds it.

    ``rtt_ms`` / ``rtt_jitter_ms`` the measured median round trip and its jitter, ms, over
    ``rtt_samples`` samples; ``latency`` the controller's range (None: not checked); ``mode``
    the mode flown (``ground``, ``ground+predictor``); ``controller`` its name, for the reason.
    """
    lim = limits or PrearmLimits()
    if not lim.check_latency or latency is None:
        return []
    if rtt_samples < lim.min_rtt_samples or not math.isfinite(rtt_ms):
        return []
    held = latency.holds(mode)
    if held is not None and rtt_ms <= held:
        return []
    best = latency.best_mode()
    if best is not None and best[0] != mode and rtt_ms <= best[1]:
        fix = f"fly mode {best[0]} (holds {best[1]:g} ms)"
        if best[0] == "ground+predictor":
            fix = f"fly with the delay predictor, --predict (holds {best[1]:g} ms)"
        elif best[0] == "onboard":
            fix = (
                f"fly on board, --mode onboard (holds {best[1]:g} ms; the vehicle's onboard_controller "
                f"must be {controller})"
            )
    else:
        fix = "shorten the link (a closer radio, a higher air rate) or fly a controller that holds it"
    what = "nothing measured" if held is None else f"{held:g} ms"
    return [
        Refusal(
            "link_latency",
            f"the link's round trip is {rtt_ms:.0f} ms (jitter {rtt_jitter_ms:.0f} ms), "
            f"more than {controller} "
            f"holds in {mode} mode ({what}, {latency.source or 'its latency table'}): {fix}",
        )
    ]
