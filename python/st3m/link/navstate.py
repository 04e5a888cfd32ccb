"""The ground station's navigation filter: ``st3m_nav`` (the C core, host library) on TELEMETRY and positions.

:class:`GroundNav` predicts the C filter (:class:`st3m.nav.cbind.CNav`) with
every TELEMETRY frame's IMU (accelerometer and gyro, 100 Hz, dt from the
frames' vehicle clock) and fuses each new position sample's position and
velocity at its true measurement time: its ``t_us`` when it carries the
vehicle clock, else the TELEMETRY instant less the sample's wall age since
it arrived and the age its source reported (``age_ms``). A sample measured
after the newest TELEMETRY frame (the position source does not cross the
radio, TELEMETRY does) waits until a frame reaches its time: the filter
would take it as measured now, 50-150 ms early through a radio, which at
cruise speed is a metre off and gets it gated out, sample after sample. Each sample is
fused with the accuracy it reports (:meth:`PositionSample.sigmas`) and, when it
reports one (``corr_time_s``), the correlation time of its position error: the
filter then carries that error as a Gauss-Markov state (a GPS's error is
correlated over seconds; fused as white it would make the filter
over-confident). The
estimate it gives the controllers is the filter's current state (position,
velocity, attitude) and the gyro less the filter's gyro bias: attitude aiding
uses the accelerometer against the filter's velocity model, never a
differentiated velocity.

Gyro rest calibration: the vehicle rests before it may arm, so the filter
starts only after ``calib_s`` of still TELEMETRY (every frame's gyro below
0.05 rad/s per axis and the specific force within 0.5 m/s^2 of g), and the
mean gyro of that window is taken off every gyro sample
(:func:`st3m.nav.calib.rest_gyro_bias`), and the filter starts with that
calibration's uncertainty as its gyro-bias sigma (at least 0.002 rad/s) rather
than the wide default (0.05 rad/s). The yaw-rate bias is unobservable in a
hover (nothing measures heading), so without this the yaw drifts at the bias
(0.01 rad/s is 6 deg in 10 s) until the flight accelerates, and with the wide
sigma the filter's yaw wanders on weak velocity coupling (6-16 deg in the
transition's 8 s of hover) before the acceleration makes it observable.
A vehicle that is not still for ``calib_max_s`` starts uncalibrated;
``calib_s = 0`` starts at once without a calibration.

The estimate is valid while the filter is aligned, has a position, and has
accepted (fused, not gated out) a position sample measured at most
``coast_s`` ago (it dead-reckons on
the IMU through a dropout that long). :meth:`GroundNav.accuracy` reports the
filter's own 1-sigma errors (from its covariance) and the source's reported
accuracy, for the pre-arm checks, the status line and the log.

Height sensors (ALT_SENSORS, :meth:`GroundNav.update_alt`): each new baro
reading (``baro_sigma_m``) and each valid range-finder reading (its sigma
``range_sigma_m`` plus ``range_sigma_frac`` of the range) is fused at its
vehicle-clock time. Once a baro is fused, the filter is also told, while the
vehicle is DISARMED and still, that it rests at ``rest_height_m`` (NED down of
the navigated point on the ground at the take-off point, the ground of the
flight frame being z = 0: the supervisor gives minus the gear height), 2 cm, at most at
10 Hz: that ties the baro's offset to the ground, so the height flown is the
one above the take-off point (as ArduPilot zeroes its baro at arming), not
the GPS's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from st3m.errors import St3mError
from st3m.link.estimator import Estimate, u32_diff_us
from st3m.link.position import PositionSample
from st3m.protocol import AltSensors, Telemetry
from st3m.sim.plant import FlightState

__all__ = ["GroundNav", "NavAccuracy"]

_G = 9.80665
_GAP_MAX_S = 1.0  # a longer telemetry gap is predicted as this long (the estimate coasts at most coast_s)
_STEP_S = 0.0105  # lost frames: the gap is predicted in steps of at most about one 10 ms slot
_AHEAD_MAX = 64  # samples kept waiting for the filter's clock (0.64 s of a 100 Hz source)


@dataclass(frozen=True, slots=True)
class NavAccuracy:
    """What the filter knows of itself and of its source (1-sigma; m, m/s, deg).

    ``pos_h_m`` / ``pos_v_m``: the filter's position error, horizontal (per
    axis, the larger) and vertical; ``vel_m_s`` velocity (per axis, the
    largest); ``tilt_deg`` roll/pitch (the larger); ``source_h_m`` /
    ``source_v_m`` / ``source_vel_m_s``: the newest sample's reported
    accuracy; ``fused`` position samples fused, ``rejected`` gated out,
    ``since_fix_s`` vehicle seconds since the newest fused sample's
    measurement (inf: none).
    """

    pos_h_m: float
    pos_v_m: float
    vel_m_s: float
    tilt_deg: float
    source_h_m: float
    source_v_m: float
    source_vel_m_s: float
    fused: int
    rejected: int
    since_fix_s: float

    def as_dict(self) -> dict[str, float | int | None]:
        """For the flight log: floats rounded to 0.1 mm, non-finite ones None."""
        out: dict[str, float | int | None] = {}
        for f in self.__slots__:
            v = getattr(self, f)
            out[f] = v if isinstance(v, int) else (round(v, 4) if math.isfinite(v) else None)
        return out


def _yaw(q) -> float:
    w, x, y, z = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


class GroundNav:
    """``st3m_nav`` fed from TELEMETRY and position samples (see the module docstring).

    ``coast_s``: vehicle seconds the estimate stays valid after the newest
    accepted position sample's measurement time (5 s, as PX4 EKF2's
    ``EKF2_NOAID_TOUT``: the gps preset's dropouts are exponential with a 1 s
    mean, and one of 4.4 s was seen in ``st3m bench source``; stopping the
    commands sends the vehicle into its failsafe hold mid-flight, worse than
    5 s of dead reckoning on an estimated-bias IMU).
    ``calib_s`` / ``calib_max_s``: the gyro rest calibration (module docstring), s.
    """

    def __init__(
        self,
        coast_s: float = 5.0,
        calib_s: float = 2.0,
        calib_max_s: float = 10.0,
        baro_sigma_m: float = 0.15,
        range_sigma_m: float = 0.02,
        range_sigma_frac: float = 0.005,
        rest_height_m: float | None = 0.0,
    ) -> None:
        if not (math.isfinite(coast_s) and coast_s > 0):
            raise St3mError(f"navigation coast time must be a finite number of seconds > 0, got {coast_s!r}")
        if not (
            math.isfinite(calib_s) and calib_s >= 0 and math.isfinite(calib_max_s) and calib_max_s >= calib_s
        ):
            raise St3mError(
                "gyro calibration needs 0 <= calib_s <= calib_max_s (finite, s), "
                f"got {calib_s!r}, {calib_max_s!r}"
            )
        for name, v in (("baro", baro_sigma_m), ("range", range_sigma_m)):
            if not (math.isfinite(v) and v > 0):
                raise St3mError(f"{name} sigma must be a finite number of metres > 0, got {v!r}")
        self.coast_s = coast_s
        self.calib_s, self.calib_max_s = calib_s, calib_max_s
        self.baro_sigma_m, self.range_sigma_m, self.range_sigma_frac = (
            baro_sigma_m,
            range_sigma_m,
            range_sigma_frac,
        )
        self.rest_height_m = rest_height_m
        self._alt_t = [None, None]  # vehicle times of the last baro / range reading fused
        self._rest_t_us: int | None = None
        self.alt_fed = [0, 0]  # baro / range readings handed to the filter
        self._alt_flags: int | None = None  # flags of the newest ALT_SENSORS (None: none received)
        self.gyro_offset = np.zeros(3)  # rad/s, the rest calibration (taken off every gyro sample)
        self.gyro_bias_sigma: float | None = None  # rad/s, its uncertainty (None: not calibrated)
        self.calibrated = False
        self._still: list[tuple[float, float, float]] = []
        self._t_first: int | None = None
        self._still_t0 = 0
        self.nav = None
        self._t_us: int | None = None
        self._last_key: tuple | None = None
        self._fix_t_us: int | None = None  # measurement time (vehicle clock) of the newest accepted position
        self._queued: list[int] = []  # measurement times of positions queued in the filter, oldest first
        self._n_fused = 0
        self._n_rej = 0
        self._sample: PositionSample | None = None
        self._ahead: list[tuple[int, PositionSample]] = []  # (t_meas, sample) not fused yet, oldest first
        self.fed = 0  # position samples handed to the filter
        self.refused = 0  # ... refused by it (too old for its horizon, queue full)

    def _start(self, tel: Telemetry) -> None:
        from st3m.nav.cbind import CNav, c_default_config

        cfg = c_default_config().with_(yaw0_rad=_yaw(tel.quat))
        if self.gyro_bias_sigma is not None:
            cfg = cfg.with_(sigma_gyro_bias0=min(cfg.sigma_gyro_bias0, self.gyro_bias_sigma))
        self.nav = CNav(cfg)

    def update(self, tel: Telemetry, sample: PositionSample | None, sample_age_s: float) -> None:
        """One TELEMETRY frame and the newest position sample (its wall age since arrival, s)."""
        if not (all(map(math.isfinite, tel.accel)) and all(map(math.isfinite, tel.gyro))):
            return
        if self.nav is None:
            q = tel.quat
            if not all(map(math.isfinite, q)) or sum(x * x for x in q) < 0.25 or not self._calibrate(tel):
                return
            self._start(tel)
            self._t_us = tel.time_us
        dt = u32_diff_us(tel.time_us, self._t_us) * 1e-6
        self._t_us = tel.time_us
        if dt > 0.0:
            # lost TELEMETRY frames: the gap is predicted with the newest IMU sample (held), in slot-sized
            # steps, so the state keeps up with the vehicle clock (the filter clamps a single dt to 50 ms)
            dt = min(dt, _GAP_MAX_S)
            n = max(1, math.ceil(dt / _STEP_S))
            g = self.gyro_offset
            w = (tel.gyro[0] - g[0], tel.gyro[1] - g[1], tel.gyro[2] - g[2])
            for _ in range(n):
                self.nav.predict(tel.accel, w, dt / n)
            self._decided()
            self._rest(tel)
        if sample is not None:
            key = (sample.seq, sample.t_us, sample.received)
            if key != self._last_key:
                self._last_key = key
                self._sample = sample
                if sample.vehicle_clock and sample.t_us is not None:
                    t_meas = sample.t_us
                else:
                    age_us = (max(sample_age_s, 0.0) + sample.age_s) * 1e6
                    t_meas = (tel.time_us - int(round(age_us))) & 0xFFFFFFFF
                self._ahead.append((t_meas, sample))
                del self._ahead[:-_AHEAD_MAX]
        # a sample measured after this frame (the source is not delayed by the radio, TELEMETRY is)
        # waits until the filter's clock reaches it: the filter would fuse it as measured now
        due = [x for x in self._ahead if u32_diff_us(x[0], tel.time_us) <= 0]
        if not due:
            return
        self._ahead = [x for x in self._ahead if u32_diff_us(x[0], tel.time_us) > 0]
        t_meas, sample = due[-1]  # the newest due one (the older ones are no news)
        self._fuse(tel, sample, t_meas)

    def _fuse(self, tel: Telemetry, sample: PositionSample, t_meas: int) -> None:
        sh, sv, svel = sample.sigmas()
        self.fed += 1
        ok = self.nav.fuse_pos(sample.pos, (sh, sh, sv), t_meas, tel.time_us, sample.corr_time_s or 0.0)
        self.nav.fuse_vel(sample.vel, (svel, svel, svel), t_meas, tel.time_us)
        if not ok:
            self.refused += 1
        else:
            self._queued.append(t_meas)
        self._decided()

    def update_alt(self, alt: AltSensors) -> None:
        """One ALT_SENSORS frame: its new, valid readings fused at their vehicle-clock time."""
        self._alt_flags = alt.flags
        if self.nav is None or self._t_us is None:
            return
        now = self._t_us
        if alt.baro_ok and math.isfinite(alt.baro_alt_m) and alt.baro_t_us != self._alt_t[0]:
            self._alt_t[0] = alt.baro_t_us
            self.alt_fed[0] += 1
            self.nav.fuse_baro(alt.baro_alt_m, self.baro_sigma_m, alt.baro_t_us, now)
        if (
            alt.range_ok
            and math.isfinite(alt.range_m)
            and alt.range_m > 0
            and alt.range_t_us != self._alt_t[1]
        ):
            self._alt_t[1] = alt.range_t_us
            self.alt_fed[1] += 1
            sig = self.range_sigma_m + self.range_sigma_frac * alt.range_m
            self.nav.fuse_range(alt.range_m, sig, alt.range_t_us, now)

    def height_sensors(self) -> dict[str, str | int]:
        """Each height sensor as the vehicle reports it ('none': absent or no ALT_SENSORS; 'ok'; 'invalid')
        and the readings handed to the filter, for the status line and the log."""
        f = self._alt_flags or 0

        def one(present: int, valid: int) -> str:
            return "none" if not f & present else ("ok" if f & valid else "invalid")

        return {"baro": one(0x01, 0x02), "range": one(0x04, 0x08),
                "baro_fed": self.alt_fed[0], "range_fed": self.alt_fed[1]}  # fmt: skip

    def _rest(self, tel: Telemetry) -> None:
        """DISARMED, still, with a baro: the resting height (module docstring), at most 10 Hz."""
        if self.rest_height_m is None or tel.state != 0 or not self.nav.diag()["baro_valid"]:
            return
        f = math.sqrt(sum(a * a for a in tel.accel))
        w = np.asarray(tel.gyro, dtype=float) - self.gyro_offset
        if float(np.max(np.abs(w))) >= 0.05 or abs(f - _G) >= 0.5:
            return
        if self._rest_t_us is not None and 0 <= u32_diff_us(tel.time_us, self._rest_t_us) < 100_000:
            return
        self._rest_t_us = tel.time_us
        self.nav.fuse_height(self.rest_height_m, 0.02, tel.time_us, tel.time_us)

    def _decided(self) -> None:
        """Follow the filter's verdicts: the newest position it *accepted* (not gated out) is the fix."""
        d = self.nav.diag()
        fused, rej = d["fused_pos"], d["rej_pos"]
        n_f, n_r = fused - self._n_fused, rej - self._n_rej
        self._n_fused, self._n_rej = fused, rej
        done = self._queued[: n_f + n_r]
        del self._queued[: n_f + n_r]
        if n_f > 0 and done:
            t = done[-1]  # verdicts of one frame: taken as the newest accepted
            if self._fix_t_us is None or u32_diff_us(t, self._fix_t_us) > 0:
                self._fix_t_us = t

    def _calibrate(self, tel: Telemetry) -> bool:
        """Collect still frames; True once the filter may start (calibrated, or given up; calib_s 0: none)."""
        if self.calib_s == 0.0:
            return True
        if self._t_first is None:
            self._t_first = tel.time_us
        f = math.sqrt(sum(a * a for a in tel.accel))
        if max(abs(x) for x in tel.gyro) < 0.05 and abs(f - _G) < 0.5:
            if not self._still:
                self._still_t0 = tel.time_us
            self._still.append(tuple(tel.gyro))
            if u32_diff_us(tel.time_us, self._still_t0) * 1e-6 >= self.calib_s and len(self._still) >= 2:
                from st3m.nav.calib import rest_gyro_bias

                self.gyro_offset, self.gyro_bias_sigma = rest_gyro_bias(self._still)
                self.calibrated = True
                return True
        else:
            self._still = []
        return u32_diff_us(tel.time_us, self._t_first) * 1e-6 >= self.calib_max_s

    def since_fix_s(self, tel: Telemetry) -> float:
        """Vehicle seconds from the newest accepted position's measurement to ``tel`` (inf: none yet).

        Accepted: fused, not gated out; a filter that rejects every sample (it
        has diverged from its source) goes stale after ``coast_s`` like one
        that gets none, and the ground station stops commanding.
        """
        if self._fix_t_us is None:
            return math.inf
        return u32_diff_us(tel.time_us, self._fix_t_us) * 1e-6

    def estimate(self, tel: Telemetry) -> Estimate | None:
        """The filter's state at ``tel`` as an :class:`Estimate`, None while it is not valid."""
        if self.nav is None or not self.since_fix_s(tel) <= self.coast_s:
            return None
        p, v, q = self.nav.output()
        if not (np.isfinite(p).all() and np.isfinite(v).all() and np.isfinite(q).all()):
            return None
        q = q / np.linalg.norm(q)
        w, x, y, z = q
        R = np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ])  # fmt: skip
        bg = self.nav.state()[13:16]
        omega = np.asarray(tel.gyro, dtype=np.float64) - self.gyro_offset - bg
        st = FlightState(pos=p[None, :], vel_body=(R.T @ v)[None, :], quat=q[None, :], omega=omega[None, :])
        lag = 0
        if self._sample is not None and self._sample.vehicle_clock and self._sample.t_us is not None:
            lag = u32_diff_us(tel.time_us, self._sample.t_us)
        return Estimate(st, v.copy(), R, lag)

    def accuracy(self, tel: Telemetry) -> NavAccuracy | None:
        """The filter's and the source's accuracy now (None before the first TELEMETRY frame)."""
        if self.nav is None:
            return None
        sd = np.sqrt(np.maximum(np.diag(self.nav.covariance()), 0.0))
        d = self.nav.diag()
        src = self._sample.sigmas() if self._sample is not None else (math.inf,) * 3
        return NavAccuracy(
            pos_h_m=float(max(sd[0], sd[1])),
            pos_v_m=float(sd[2]),
            vel_m_s=float(max(sd[3:6])),
            tilt_deg=float(math.degrees(max(sd[6], sd[7]))),
            source_h_m=float(src[0]),
            source_v_m=float(src[1]),
            source_vel_m_s=float(src[2]),
            fused=int(d["fused_pos"]),
            rejected=int(d["rej_pos"]),
            since_fix_s=self.since_fix_s(tel),
        )
