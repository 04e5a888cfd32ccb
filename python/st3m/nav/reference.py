"""A float64 reference of ``st3m_nav`` (firmware/lib/st3m_core/src/st3m_nav.[ch]).

The same error-state Kalman filter, step for step, written for reading and
for the parity test against the C build (``tests/test_nav_parity.py``): the
IMU is integrated into 10 ms slots, the filter lives ``HORIZON_US`` behind
the newest IMU sample, and position/velocity samples are fused when the
delayed state reaches their true time, and so are the height samples
(barometer with its offset state ``bb``, downward range finder, direct
height); a position source whose error is correlated (``fuse_pos(...,
corr_time_s=tau)``) has that error as a Gauss-Markov state ``bp``. See the C
header for the design and its reasons; this module keeps the C names
(``p, v, q, ba, bg, bb, bp, P``).

Frames: body FRD, world NED, ``q = (w, x, y, z)`` body -> NED. The clock is
an unbounded Python int of microseconds (the C clock is u32 and wraps).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from st3m.errors import St3mError

__all__ = ["NavConfig", "NavReference", "GRAVITY", "SLOT_US", "HORIZON_US", "GATE_NIS", "GATE_NIS1"]

GRAVITY = 9.80665
SLOT_US = 10_000
HORIZON_US = 200_000
BUF_SLOTS = 32
MEAS_QUEUE = 24
GATE_NIS = 16.27
GATE_NIS1 = 10.83
RNG_COS_MIN = 0.866
RNG_RESET_N = 5
BARO_REINIT_N = 10
POS_V_SCALE_MIN_M = 0.2
GM_WHITE = 0.01  # correlated source: its white part, fraction of its sigma
GM_TAU_MAX_S = 3600.0
VAR_MIN = 1e-12
DT_MAX_S = 0.05
N = 19
IP, IV, IT, IBA, IBG, IBB, IGP = 0, 3, 6, 9, 12, 15, 16


@dataclass(frozen=True)
class NavConfig:
    """Noise densities and initial 1-sigma uncertainties (as ``st3m_nav_config_t``).

    acc_noise m/s^2/sqrt(Hz), gyro_noise rad/s/sqrt(Hz), acc_bias_rw m/s^3/sqrt(Hz),
    gyro_bias_rw rad/s^2/sqrt(Hz); sigma_vel0 m/s, sigma_tilt0 and sigma_yaw0 rad,
    sigma_acc_bias0 m/s^2, sigma_gyro_bias0 rad/s; the bias clamps in the same
    units; yaw0_rad the initial yaw; gate_nis the 3-DOF chi-square bound;
    baro_bias_rw the baro offset's random walk, m/sqrt(s); rng_offset_m the
    range finder's zero above the navigated point, m; pos_v_scale_baro the factor on
    the position samples' vertical sigma once the baro's offset is set.
    """

    acc_noise: float = 0.004 * GRAVITY * 0.1 * 10.0
    gyro_noise: float = 0.005 * 0.0174532925 * 10.0
    acc_bias_rw: float = 0.002
    gyro_bias_rw: float = 0.0001
    sigma_vel0: float = 0.5
    sigma_tilt0: float = 0.1
    sigma_yaw0: float = 0.05
    sigma_acc_bias0: float = 0.3
    sigma_gyro_bias0: float = 0.05
    acc_bias_max: float = 1.0
    gyro_bias_max: float = 0.35
    yaw0_rad: float = 0.0
    gate_nis: float = GATE_NIS
    baro_bias_rw: float = 0.01
    rng_offset_m: float = 0.05
    pos_v_scale_baro: float = 10.0

    def __post_init__(self):
        for name in (
            "acc_noise",
            "gyro_noise",
            "sigma_vel0",
            "sigma_tilt0",
            "sigma_yaw0",
            "sigma_acc_bias0",
            "sigma_gyro_bias0",
        ):
            if not getattr(self, name) > 0:
                raise St3mError(f"NavConfig.{name} must be > 0 (got {getattr(self, name)})")

    def with_(self, **kw) -> NavConfig:
        return replace(self, **kw)


def _qmul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def _qnorm(q):
    n = float(np.linalg.norm(q))
    if not (n > 1e-6) or not np.isfinite(n):
        return np.array([1.0, 0.0, 0.0, 0.0])
    q = q / n
    return -q if q[0] < 0 else q


def _qexp(th):
    a = float(np.linalg.norm(th))
    if a < 1e-6:
        q = np.concatenate(([1.0], 0.5 * th))
    else:
        q = np.concatenate(([np.cos(0.5 * a)], np.sin(0.5 * a) / a * th))
    return _qnorm(q)


def _qlog(q):
    s = float(np.linalg.norm(q[1:]))
    k = 2.0 / (q[0] if q[0] > 1e-6 else 1.0) if s < 1e-6 else 2.0 * np.arctan2(s, q[0]) / s
    return k * q[1:]


def _qrot(q):
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _skew(a):
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _quat_from_euler(roll, pitch, yaw):
    cr, sr = np.cos(0.5 * roll), np.sin(0.5 * roll)
    cp, sp = np.cos(0.5 * pitch), np.sin(0.5 * pitch)
    cy, sy = np.cos(0.5 * yaw), np.sin(0.5 * yaw)
    return _qnorm(
        np.array(
            [
                cr * cp * cy + sr * sp * sy,
                sr * cp * cy - cr * sp * sy,
                cr * sp * cy + sr * cp * sy,
                cr * cp * sy - sr * sp * cy,
            ]
        )
    )


@dataclass
class _Slot:
    dang: np.ndarray
    dvel: np.ndarray
    dt: float


class NavReference:
    """The filter, float64. Same calls as the C: predict, fuse_pos, fuse_vel, output."""

    def __init__(self, cfg: NavConfig | None = None):
        self.cfg = cfg or NavConfig()
        self.t_us = 0
        self.counts = dict(
            fused_pos=0, fused_vel=0, rej_pos=0, rej_vel=0, late=0, full=0, bad_input=0, resets=0,
            fused_baro=0, fused_rng=0, rej_baro=0, rej_rng=0, rng_resets=0, fused_hgt=0, rej_hgt=0,
        )  # fmt: skip
        self.nis_pos = 0.0
        self.nis_vel = 0.0
        self.nis_baro = 0.0
        self.nis_rng = 0.0
        self._reset()

    def _reset(self):
        c = self.cfg
        self.p = np.zeros(3)
        self.v = np.zeros(3)
        self.a_del = np.zeros(3)
        self.q = np.array([1.0, 0.0, 0.0, 0.0])
        self.ba = np.zeros(3)
        self.bg = np.zeros(3)
        self.bb = 0.0
        self.bp = np.zeros(3)
        self.gm_tau_s = 0.0
        self.gm_var = np.zeros(3)
        d = np.concatenate(
            [
                [1e4] * 3,
                [c.sigma_vel0**2] * 3,
                [c.sigma_tilt0**2] * 2,
                [c.sigma_yaw0**2],
                [c.sigma_acc_bias0**2] * 3,
                [c.sigma_gyro_bias0**2] * 3,
                [1e4],
                [VAR_MIN] * 3,
            ]
        )
        self.P = np.diag(d)
        self.aligned = False
        self.pos_valid = False
        self.baro_valid = False
        self.rej_run_baro = 0
        self.rej_run_rng = 0
        self._acc = _Slot(np.zeros(3), np.zeros(3), 0.0)
        self._acc_q = np.array([1.0, 0.0, 0.0, 0.0])
        self._acc_us = 0
        self._ring: list[tuple[_Slot, int]] = []
        self._queue: list[tuple[int, np.ndarray, np.ndarray, int]] = []
        self.t_del_us = self.t_us

    # -- numerics ------------------------------------------------------------------
    def _cov_fix(self):
        c = self.cfg
        self.P = 0.5 * (self.P + self.P.T)
        vmax = np.concatenate(
            [np.repeat([1e6, 1e4, 1.0, c.sigma_acc_bias0**2, c.sigma_gyro_bias0**2], 3), [1e4], [1e4] * 3]
        )
        idx = np.arange(N)
        self.P[idx, idx] = np.clip(np.diag(self.P), VAR_MIN, vmax)
        self.ba = np.clip(self.ba, -c.acc_bias_max, c.acc_bias_max)
        self.bg = np.clip(self.bg, -c.gyro_bias_max, c.gyro_bias_max)

    def _finite(self):
        xs = (self.p, self.v, self.q, self.ba, self.bg, self.P, self.bb, self.bp)
        return all(np.all(np.isfinite(x)) for x in xs)

    @staticmethod
    def _nominal(p, v, q, ba, bg, s: _Slot):
        dvc = s.dvel - ba * s.dt
        dac = s.dang - bg * s.dt
        dvn = _qrot(q) @ dvc
        dvn[2] += GRAVITY * s.dt
        p = p + v * s.dt + 0.5 * dvn * s.dt
        v = v + dvn
        q = _qnorm(_qmul(q, _qexp(dac)))
        return p, v, q

    # -- the delayed filter ---------------------------------------------------------
    def _delayed_step(self, s: _Slot):
        T = s.dt
        if not self.aligned and T > 0:
            f = s.dvel / T
            roll = np.arctan2(-f[1], -f[2])
            pitch = np.arctan2(f[0], np.hypot(f[1], f[2]))
            self.q = _quat_from_euler(roll, pitch, self.cfg.yaw0_rad)
            self.aligned = True
        dvc = s.dvel - self.ba * T
        dac = s.dang - self.bg * T
        R = _qrot(self.q)
        F = np.eye(N)
        F[IP : IP + 3, IV : IV + 3] = T * np.eye(3)
        F[IV : IV + 3, IT : IT + 3] = -R @ _skew(dvc)
        F[IV : IV + 3, IBA : IBA + 3] = -R * T
        F[IT : IT + 3, IT : IT + 3] = np.eye(3) - _skew(dac)
        F[IT : IT + 3, IBG : IBG + 3] = -T * np.eye(3)
        c = self.cfg
        q5 = [0.0, c.acc_noise**2 * T, c.gyro_noise**2 * T, c.acc_bias_rw**2 * T, c.gyro_bias_rw**2 * T]
        q_gm = np.zeros(3)
        if self.gm_tau_s > 0:  # first-order Gauss-Markov: decays by phi, driven to its variance
            phi = float(np.exp(-T / self.gm_tau_s))
            F[IGP : IGP + 3, IGP : IGP + 3] = phi * np.eye(3)
            q_gm = self.gm_var * (1.0 - phi * phi)
            self.bp = self.bp * phi
        Q = np.diag(np.concatenate([np.repeat(q5, 3), [c.baro_bias_rw**2 * T], q_gm]))
        self.P = F @ self.P @ F.T + Q
        if T > 0:  # the slot's NED acceleration: a velocity sample is v(t_meas) = v - a dtm
            self.a_del = R @ dvc / T + np.array([0.0, 0.0, GRAVITY])
        self.p, self.v, self.q = self._nominal(self.p, self.v, self.q, self.ba, self.bg, s)
        self.t_del_us += int(T * 1e6 + 0.5)
        self._cov_fix()
        self._fuse_due()
        if not self._finite():
            self.counts["resets"] += 1
            self._reset()

    def _fuse_due(self):
        while True:
            due = [(self.t_del_us - m[3], i) for i, m in enumerate(self._queue) if self.t_del_us - m[3] >= 0]
            if not due:
                return
            age, i = max(due, key=lambda x: (x[0], -x[1]))
            m = self._queue[i]
            self._queue[i] = self._queue[-1]
            self._queue.pop()
            self._update(*m)

    def _gm_source(self, var, tau) -> bool:
        """The sample's error model: the bias state on (tau > 0) or off (tau = 0); True if on."""
        on = tau > 0
        if not on and not self.gm_tau_s > 0:
            return False
        var_b = var * (1.0 - GM_WHITE**2) if on else np.zeros(3)
        if on != (self.gm_tau_s > 0):  # switched on or off: the bias starts afresh
            self.P[IGP : IGP + 3, :] = 0.0
            self.P[:, IGP : IGP + 3] = 0.0
            self.P[IGP : IGP + 3, IGP : IGP + 3] = np.diag(var_b if on else np.full(3, VAR_MIN))
            self.bp = np.zeros(3)
        self.gm_tau_s = float(tau)
        self.gm_var = var_b
        return on

    def _update(self, kind, z, var, t_us, tau=0.0):
        dtm = (self.t_del_us - t_us) * 1e-6
        if kind >= 2:
            self._update_height(kind, float(z[0]), float(var[0]), dtm)
            return
        H = np.zeros((3, N))
        if kind == 0:
            gm = self._gm_source(var, tau)
            if not self.pos_valid:
                self.p = z - self.bp + self.v * dtm
                self.P[IP : IP + 3, :] = 0.0
                self.P[:, IP : IP + 3] = 0.0
                self.P[IP : IP + 3, IP : IP + 3] = np.diag(var)
                if gm:  # p = z - b - white: anticorrelated with the bias
                    cross = -np.diag(np.diag(self.P)[IGP : IGP + 3])
                    self.P[IP : IP + 3, IGP : IGP + 3] = cross
                    self.P[IGP : IGP + 3, IP : IP + 3] = cross
                self.pos_valid = True
                self.counts["fused_pos"] += 1
                self.nis_pos = 0.0
                self._cov_fix()
                return
            if gm:  # the correlated part is the bias state's; the white rest is R
                var = var * GM_WHITE**2
            elif self.baro_valid and self.cfg.pos_v_scale_baro > 1.0 and var[2] >= POS_V_SCALE_MIN_M**2:
                var = var.copy()
                var[2] *= self.cfg.pos_v_scale_baro**2
            y = z - (self.p - self.v * dtm + (self.bp if gm else 0.0))
            H[:, IP : IP + 3] = np.eye(3)
            H[:, IV : IV + 3] = -dtm * np.eye(3)
            if gm:
                H[:, IGP : IGP + 3] = np.eye(3)
        else:
            y = z - (self.v - self.a_del * dtm)
            H[:, IV : IV + 3] = np.eye(3)
        S = H @ self.P @ H.T + np.diag(var)
        det = float(np.linalg.det(S))
        if not (det > 0) or not np.isfinite(det):
            return
        Si = np.linalg.inv(S)
        nis = float(y @ Si @ y)
        name = "pos" if kind == 0 else "vel"
        setattr(self, f"nis_{name}", nis)
        if not nis <= self.cfg.gate_nis:
            self.counts[f"rej_{name}"] += 1
            return
        K = self.P @ H.T @ Si
        dx = K @ y
        self.P = self.P - K @ (H @ self.P)
        self._inject(dx)
        self._cov_fix()
        self.counts[f"fused_{name}"] += 1

    def _inject(self, dx):
        self.p = self.p + dx[IP : IP + 3]
        self.v = self.v + dx[IV : IV + 3]
        self.ba = self.ba + dx[IBA : IBA + 3]
        self.bg = self.bg + dx[IBG : IBG + 3]
        self.bb = self.bb + dx[IBB]
        if self.gm_tau_s > 0:
            self.bp = self.bp + dx[IGP : IGP + 3]
        self.q = _qnorm(_qmul(self.q, _qexp(dx[IT : IT + 3])))

    def _update1(self, h, y, r):
        """Scalar update, gated at GATE_NIS1: (accepted, nis)."""
        PHt = self.P @ h
        S = r + float(h @ PHt)
        if not (S > 0) or not np.isfinite(S):
            return False, 0.0
        nis = y * y / S
        if not nis <= GATE_NIS1:
            return False, nis
        K = PHt / S
        self.P = self.P - np.outer(K, PHt)
        self._inject(K * y)
        self._cov_fix()
        return True, nis

    def _update_height(self, kind, z, r, dtm):
        pd = self.p[2] - self.v[2] * dtm
        h = np.zeros(N)
        if not self.pos_valid:  # no height to work from yet
            self.counts[{2: "rej_baro", 3: "rej_rng", 4: "rej_hgt"}[kind]] += 1
            return
        if kind == 4:  # z = p_d(t_meas)
            h[IP + 2], h[IV + 2] = 1.0, -dtm
            ok, _ = self._update1(h, z - pd, r)
            self.counts["fused_hgt" if ok else "rej_hgt"] += 1
            return
        if kind == 2:
            if not self.baro_valid:  # bb = z + p_d(t_meas), its covariance from p_d's
                row = self.P[:, IP + 2] - dtm * self.P[:, IV + 2]
                row[IBB] = 0.0
                g = np.zeros(N)
                g[IP + 2], g[IV + 2] = 1.0, -dtm
                pbb = r + float(g @ row)
                self.P[IBB, :] = row
                self.P[:, IBB] = row
                self.P[IBB, IBB] = pbb
                self.bb = z + pd
                self.baro_valid = True
                self.rej_run_baro = 0
                self.nis_baro = 0.0
                self.counts["fused_baro"] += 1
                self._cov_fix()
                return
            h[IP + 2], h[IV + 2], h[IBB] = -1.0, dtm, 1.0
            ok, nis = self._update1(h, z - (-pd + self.bb), r)
            if ok:
                self.counts["fused_baro"] += 1
                self.rej_run_baro = 0
            else:
                self.counts["rej_baro"] += 1
                self.rej_run_baro += 1
                if self.rej_run_baro >= BARO_REINIT_N:
                    self.baro_valid = False
                    self.rej_run_baro = 0
            self.nis_baro = nis
            return
        c = float(_qrot(self.q)[2, 2])
        if not c >= RNG_COS_MIN:
            self.counts["rej_rng"] += 1
            return
        h[IP + 2], h[IV + 2] = -1.0 / c, dtm / c
        ok, nis = self._update1(h, z - (-pd + self.cfg.rng_offset_m) / c, r)
        if ok:
            self.counts["fused_rng"] += 1
            self.rej_run_rng = 0
        else:
            self.counts["rej_rng"] += 1
            self.rej_run_rng += 1
            if self.rej_run_rng >= RNG_RESET_N:  # the height to the range
                pd_new = self.cfg.rng_offset_m - z * c + self.v[2] * dtm
                shift = pd_new - self.p[2]
                self.P[IP + 2, :] = 0.0
                self.P[:, IP + 2] = 0.0
                self.P[IP + 2, IP + 2] = r * c * c
                self.p[2] = pd_new
                if self.baro_valid:
                    self.bb += shift
                self.counts["rng_resets"] += 1
                self.rej_run_rng = 0
                self._cov_fix()
        self.nis_rng = nis

    # -- the public calls -------------------------------------------------------------
    def predict(self, accel_frd, gyro_frd, dt: float) -> bool:
        """One IMU sample (m/s^2 specific force, rad/s, body FRD), dt s. False if non-finite."""
        a = np.asarray(accel_frd, dtype=float)
        w = np.asarray(gyro_frd, dtype=float)
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(w)) and np.isfinite(dt)):
            self.counts["bad_input"] += 1
            return False
        dt = min(max(float(dt), 0.0), DT_MAX_S)
        dt_us = int(dt * 1e6 + 0.5)
        self._acc.dvel = self._acc.dvel + _qrot(self._acc_q) @ (a * dt)
        self._acc_q = _qnorm(_qmul(self._acc_q, _qexp(w * dt)))
        self._acc.dt += dt
        self._acc_us += dt_us
        self.t_us += dt_us
        if self._acc_us >= SLOT_US:
            self._acc.dang = _qlog(self._acc_q)
            if len(self._ring) == BUF_SLOTS:
                self._delayed_step(self._ring.pop(0)[0])
            self._ring.append((self._acc, self.t_us))
            self._acc = _Slot(np.zeros(3), np.zeros(3), 0.0)
            self._acc_q = np.array([1.0, 0.0, 0.0, 0.0])
            self._acc_us = 0
        while self._ring and self.t_us - self._ring[0][1] >= HORIZON_US:
            self._delayed_step(self._ring.pop(0)[0])
        return True

    def _queue_meas(self, kind, z, sigma, t_meas_us, now_us, tau=0.0) -> bool:
        z = np.atleast_1d(np.asarray(z, dtype=float))
        sigma = np.atleast_1d(np.asarray(sigma, dtype=float))
        if not (np.all(np.isfinite(z)) and np.all(np.isfinite(sigma)) and np.all(sigma > 0)):
            self.counts["bad_input"] += 1
            return False
        if not (np.isfinite(tau) and 0.0 <= tau <= GM_TAU_MAX_S):
            self.counts["bad_input"] += 1
            return False
        age = max(int(now_us) - int(t_meas_us), 0)
        t = self.t_us - age
        if self.t_del_us - t > SLOT_US:
            self.counts["late"] += 1
            return False
        if len(self._queue) == MEAS_QUEUE:
            self.counts["full"] += 1
            return False
        self._queue.append((kind, z, sigma**2, t, float(tau)))
        self._fuse_due()
        if not self._finite():
            self.counts["resets"] += 1
            self._reset()
        return True

    def fuse_pos(self, pos_ned, sigma, t_meas_us: int, now_us: int, corr_time_s: float = 0.0) -> bool:
        """A position sample (NED m, per-axis 1-sigma m) measured at t_meas_us (caller's clock).

        ``corr_time_s``: the correlation time of its error, s (first-order
        Gauss-Markov, the bias state ``bp``; 0: white).
        """
        return self._queue_meas(0, pos_ned, sigma, t_meas_us, now_us, corr_time_s)

    def fuse_vel(self, vel_ned, sigma, t_meas_us: int, now_us: int) -> bool:
        """A velocity sample (NED m/s, per-axis 1-sigma m/s) measured at t_meas_us."""
        return self._queue_meas(1, vel_ned, sigma, t_meas_us, now_us)

    def fuse_baro(self, alt_m: float, sigma_m: float, t_meas_us: int, now_us: int) -> bool:
        """A barometer sample: altitude up above its reference, m, 1-sigma m."""
        return self._queue_meas(2, [alt_m], [sigma_m], t_meas_us, now_us)

    def fuse_range(self, range_m: float, sigma_m: float, t_meas_us: int, now_us: int) -> bool:
        """A downward range finder sample: slant range to the ground, m, 1-sigma m."""
        return self._queue_meas(3, [range_m], [sigma_m], t_meas_us, now_us)

    def fuse_height(self, pos_d_m: float, sigma_m: float, t_meas_us: int, now_us: int) -> bool:
        """A direct height sample, NED down m (resting on the ground at take-off: 0), 1-sigma m."""
        return self._queue_meas(4, [pos_d_m], [sigma_m], t_meas_us, now_us)

    def state(self) -> np.ndarray:
        """The delayed state as 20 numbers: p, v, q, ba, bg, bb, bp."""
        return np.concatenate([self.p, self.v, self.q, self.ba, self.bg, [self.bb], self.bp])

    def output(self):
        """(p, v, q) at the newest IMU sample: the delayed state replayed through the buffer."""
        p, v, q = self.p.copy(), self.v.copy(), self.q.copy()
        if not self.aligned:
            return p, v, q
        for s, _ in self._ring:
            p, v, q = self._nominal(p, v, q, self.ba, self.bg, s)
        if self._acc.dt > 0:
            s = _Slot(_qlog(self._acc_q), self._acc.dvel, self._acc.dt)
            p, v, q = self._nominal(p, v, q, self.ba, self.bg, s)
        return p, v, q
