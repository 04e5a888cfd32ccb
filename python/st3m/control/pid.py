"""The dual-loop PID baseline of the paper's experiment section, batched over N vehicles.

Outer loop: three parallel position PIDs (north, east, down; derivative on
the measured velocity with the target's velocity fed forward) give an
acceleration demand, hence the specific force ``f = a - g e_z`` the rotors
must produce. It becomes the references of the inner loop - roll, pitch,
yaw and the thrust, plus the rotor tilt - through the conventional
phase-transition schedule (PX4's tiltrotor front/back transition is the
reference design):

* a blend factor ``beta`` in [0, 1] grows with the forward speed, a smoothstep
  from ``v_trans_lo_m_s`` to ``v_trans_hi_m_s``;
* ``beta = 0`` (multicopter): the rotors stay at the hover tilt and the body
  pitches to point the thrust (``theta = -alpha_f``, ``alpha_f`` the forward
  lean of ``f``);
* ``beta = 1`` (fixed-wing style): the body holds the cruise pitch
  ``cruise_pitch_deg`` (the wing at a lifting angle of attack; this airframe
  has no control surfaces, so the rotors keep the moments) and the tilt
  rotors carry the forward force: the tilt ``gamma = alpha_f + theta``;
* in between the forward force is shared; pitch beyond ``tilt_max_deg`` is
  handed to the tilt.

Inner loop: three attitude PIDs (roll, pitch, yaw; geometric attitude error
on SO(3), rate damping) give angular accelerations, times the nominal
inertia give body moments. The tilt-aware mixer (:mod:`st3m.control.mixer`)
turns thrust, tilt and moments into the five actuator commands; the hover
trim (:func:`st3m.sim.trim.hover_trim`) is the feed-forward: thrust m g and
the trim command at zero demand. Yaw is held north (like the ST3M policy's
heading term).

Gains are a frozen :class:`PIDGains` loaded from ``pid_gains.toml`` (written
by ``st3m tune-pid``, which records the command that produced it). A batch
may carry one gain set per vehicle (the tuner flies a population at once).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numba as nb
import numpy as np

from st3m.control.land import LAND_HEIGHT_M
from st3m.control.land import landed as land_detector
from st3m.control.mixer import MixerGeometry, geo_array, mix, mix_row
from st3m.errors import St3mError
from st3m.paths import check_output_path
from st3m.planning.balancepath import PlannerSettings
from st3m.sim.frames import rotmat
from st3m.sim.params import G, VehicleParams
from st3m.sim.plant import FlightState
from st3m.sim.ptable import SimOptions
from st3m.sim.trim import hover_trim

__all__ = [
    "PIDGains",
    "DualLoopPID",
    "load_gains",
    "save_gains",
    "gains_toml",
    "check_gains_path",
    "DEFAULT_GAINS_FILE",
    "GAIN_BOUNDS",
]

DEFAULT_GAINS_FILE = Path(__file__).resolve().parent / "pid_gains.toml"


@dataclass(frozen=True)
class PIDGains:
    """Gains of the dual-loop PID. Units in the names (position error in m, attitude error in rad)."""

    pos_xy_kp: float = 1.2  # 1/s^2: m/s^2 per m
    pos_xy_ki: float = 0.1  # 1/s^3
    pos_xy_kd: float = 1.8  # 1/s: m/s^2 per m/s
    pos_z_kp: float = 2.0  # 1/s^2
    pos_z_ki: float = 0.5  # 1/s^3
    pos_z_kd: float = 2.5  # 1/s
    vel_ff: float = 0.8  # fraction of the target's velocity fed forward
    att_rp_kp: float = 60.0  # 1/s^2: rad/s^2 per rad
    att_rp_ki: float = 5.0  # 1/s^3
    att_rp_kd: float = 12.0  # 1/s
    att_yaw_kp: float = 10.0  # 1/s^2
    att_yaw_ki: float = 0.5  # 1/s^3
    att_yaw_kd: float = 5.0  # 1/s
    tilt_max_deg: float = 35.0  # largest roll / pitch reference
    acc_xy_max_m_s2: float = 6.0  # largest horizontal acceleration demand
    v_trans_lo_m_s: float = 3.0  # the blend to fixed-wing style starts at this forward speed
    v_trans_hi_m_s: float = 9.0  # and is complete at this one
    cruise_pitch_deg: float = 4.0  # body pitch held in fixed-wing style

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise St3mError(f"PID gain {f.name} must be a finite number, got {v!r}")
            lo, hi = GAIN_BOUNDS[f.name]
            if not lo <= v <= hi:
                raise St3mError(f"PID gain {f.name} = {v} is outside its allowed range [{lo}, {hi}]")
        if self.v_trans_hi_m_s <= self.v_trans_lo_m_s:
            raise St3mError("PID gains: v_trans_hi_m_s must be > v_trans_lo_m_s")

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


# Search box of the tuner, also the validity range of a gains file.
GAIN_BOUNDS: dict[str, tuple[float, float]] = {
    "pos_xy_kp": (0.05, 10.0),
    "pos_xy_ki": (0.0, 3.0),
    "pos_xy_kd": (0.1, 10.0),
    "pos_z_kp": (0.05, 15.0),
    "pos_z_ki": (0.0, 5.0),
    "pos_z_kd": (0.1, 12.0),
    "vel_ff": (0.0, 1.0),
    "att_rp_kp": (2.0, 400.0),
    "att_rp_ki": (0.0, 50.0),
    "att_rp_kd": (0.5, 60.0),
    "att_yaw_kp": (0.5, 100.0),
    "att_yaw_ki": (0.0, 20.0),
    "att_yaw_kd": (0.2, 30.0),
    "tilt_max_deg": (10.0, 60.0),
    "acc_xy_max_m_s2": (1.0, 12.0),
    "v_trans_lo_m_s": (0.5, 15.0),
    "v_trans_hi_m_s": (1.0, 25.0),
    "cruise_pitch_deg": (-10.0, 15.0),
}


def load_gains(path: str | Path | None = None) -> tuple[PIDGains, dict[str, Any]]:
    """Gains and provenance (``[provenance]`` table: command, cost, ...) from a TOML file."""
    p = Path(path) if path is not None else DEFAULT_GAINS_FILE
    if not p.is_file():
        raise St3mError(f"PID gains file {p} not found; produce one with `st3m tune-pid --out {p}`")
    try:
        data = tomllib.loads(p.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise St3mError(f"{p}: not valid TOML: {exc}") from None
    g = data.get("gains")
    if not isinstance(g, dict):
        raise St3mError(f"{p}: missing [gains] table")
    names = {f.name for f in fields(PIDGains)}
    unknown, missing = sorted(set(g) - names), sorted(names - set(g))
    if unknown or missing:
        raise St3mError(f"{p}: [gains] unknown keys {unknown}, missing keys {missing}")
    return PIDGains(**{k: float(v) for k, v in g.items()}), dict(data.get("provenance", {}))


def check_gains_path(path: str | Path) -> Path:
    """Make sure a gains file can be written at ``path`` (before a search): create its folder, or
    raise :class:`St3mError`. Nothing is written to ``path`` itself."""
    return check_output_path(path, "gains file", "pid_gains.toml")


def save_gains(
    path: str | Path, gains: PIDGains, provenance: dict[str, Any], latency: dict[str, Any] | None = None
) -> None:
    """Write a gains file (its folder is created); ``provenance`` (strings and numbers) goes in
    ``[provenance]``, ``latency`` in ``[latency]`` (:mod:`st3m.control.latency`). A path that
    cannot be written is a :class:`St3mError`."""
    p = check_gains_path(path)
    try:
        p.write_text(gains_toml(gains, provenance, latency))
    except OSError as exc:
        raise St3mError(
            f"cannot write the gains file {p}: {exc.strerror or exc}; choose another --out"
        ) from None


def gains_toml(gains: PIDGains, provenance: dict[str, Any], latency: dict[str, Any] | None = None) -> str:
    """The text of a gains file, as :func:`save_gains` writes it."""

    def val(v: Any) -> str:
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return repr(float(v)) if isinstance(v, float) else str(v)

    lines = ["# Dual-loop PID gains for st3m (see python/st3m/control/pid.py). Written by `st3m tune-pid`.",
             "", "[provenance]"]  # fmt: skip
    lines += [f"{k} = {val(v)}" for k, v in provenance.items()]
    lines += ["", "[gains]"]
    lines += [f"{k} = {v!r}" for k, v in gains.to_dict().items()]
    if latency:
        lines += ["", "[latency]"]
        lines += [f"{k} = {val(v)}" for k, v in latency.items() if not isinstance(v, dict)]
        for k, v in latency.items():
            if isinstance(v, dict):
                lines += ["", f"[latency.{k}]"] + [f'"{m}" = {val(x)}' for m, x in v.items()]
    return "\n".join(lines) + "\n"


class DualLoopPID:
    """``command(state, targets) -> (N, 5)`` commands (throttle 0..1 x3, tilt rad x2).

    ``state`` has arrays ``pos`` (N, 3) m NED, ``vel_body`` (N, 3) m/s,
    ``quat`` (N, 4) wxyz body->NED, ``omega`` (N, 3) rad/s (true or
    estimated); ``targets`` (N, 3) m NED. Call :meth:`reset` before a flight.
    ``gains`` is one :class:`PIDGains` or a sequence of N (one per vehicle).
    """

    name = "pid"
    # BalancePath lead this controller is flown with by default: the PID tracks the reference
    # itself (targets on it) with the target velocity fed forward, the conventional set-up.
    planner = PlannerSettings(lead_s=0.0)
    # land detector: target on the ground and the vehicle resting on its gear -> motors idle
    land_height_m = LAND_HEIGHT_M

    def __init__(
        self,
        vehicle: VehicleParams,
        gains: PIDGains | list[PIDGains] | None = None,
        dt: float = 0.01,
        options: SimOptions | None = None,
    ) -> None:
        self.vehicle = vehicle
        self.dt = float(dt)
        self.geo = MixerGeometry.from_vehicle(vehicle)
        self.m = vehicle.m
        self.J = np.array([vehicle.mass.ixx_kgm2, vehicle.mass.iyy_kgm2, vehicle.mass.izz_kgm2])
        trim = hover_trim(vehicle, options)
        self.trim_command = trim.command
        hover = mix(np.array([vehicle.weight_n]), np.zeros(1), np.zeros((1, 3)), self.geo)[0]
        self.trim_correction = self.trim_command - hover  # feed-forward: exact trim at zero demand
        gl = [gains or PIDGains()] if not isinstance(gains, (list, tuple)) else list(gains)
        self.gains = gl
        self._k = {
            f.name: np.array([getattr(g, f.name) for g in gl], dtype=np.float64) for f in fields(PIDGains)
        }
        # the same gains as one (sets, fields) array for the compiled step; the geometry likewise
        self._gain_matrix = np.array(
            [[getattr(g, f.name) for f in fields(PIDGains)] for g in gl], dtype=np.float64
        )
        self._geo = geo_array(self.geo)
        self._cmd_lo = np.array([0.0, 0.0, 0.0, self.geo.mu_min, self.geo.mu_min])
        self._cmd_hi = np.array([1.0, 1.0, 1.0, self.geo.mu_max, self.geo.mu_max])
        self.n: int | None = None

    def gain(self, name: str, n: int) -> np.ndarray:
        k = self._k[name]
        return np.broadcast_to(k, (n,)) if k.size == 1 else k

    def reset(self, n: int) -> None:
        if len(self.gains) not in (1, n):
            raise St3mError(f"DualLoopPID has {len(self.gains)} gain sets for a batch of {n} vehicles")
        self.n = n
        self.i_pos = np.zeros((n, 3))
        self.i_att = np.zeros((n, 3))
        self.prev_target: np.ndarray | None = None
        self.v_target = np.zeros((n, 3))

    def command(self, state: FlightState, targets: np.ndarray) -> np.ndarray:
        pos = np.ascontiguousarray(state.pos, dtype=np.float64)
        n = pos.shape[0]
        if self.n != n:
            self.reset(n)
        R = rotmat(state.quat)
        vb = np.ascontiguousarray(state.vel_body, dtype=np.float64)
        w = np.ascontiguousarray(state.omega, dtype=np.float64)
        # a fresh writable copy: the previous target of the next call, and one kernel specialisation
        tgt = np.array(np.broadcast_to(np.asarray(targets, dtype=np.float64), (n, 3)), order="C")
        has_prev = self.prev_target is not None
        prev = self.prev_target if has_prev else tgt
        cmd = np.empty((n, 5))
        v = np.empty((n, 3))
        _pid_step(pos, R, vb, w, tgt, prev, has_prev, self._gain_matrix, self.i_pos, self.i_att,
                  self.v_target, self.dt, self.m, self.J, self.geo.gamma_max, self._geo,
                  self.trim_correction, v, cmd)  # fmt: skip
        self.prev_target = tgt
        # landed (PX4's land detector, simplified): idle the motors, clear the integrators
        landed = land_detector(
            tgt, pos, v, self.v_target, self.vehicle.geometry.gear_height_m, self.land_height_m
        )
        if landed.any():
            cmd[landed, 0:3] = 0.0
            cmd[landed, 3:5] = self.trim_command[3:5]
            self.i_pos[landed] = 0.0
            self.i_att[landed] = 0.0
        return np.minimum(np.maximum(cmd, self._cmd_lo), self._cmd_hi)  # = np.clip


# the columns of DualLoopPID._gain_matrix: PIDGains' fields in order
_G = {f.name: i for i, f in enumerate(fields(PIDGains))}
_XY_KP, _XY_KI, _XY_KD = _G["pos_xy_kp"], _G["pos_xy_ki"], _G["pos_xy_kd"]
_Z_KP, _Z_KI, _Z_KD, _VFF = _G["pos_z_kp"], _G["pos_z_ki"], _G["pos_z_kd"], _G["vel_ff"]
_RP_KP, _RP_KI, _RP_KD = _G["att_rp_kp"], _G["att_rp_ki"], _G["att_rp_kd"]
_Y_KP, _Y_KI, _Y_KD = _G["att_yaw_kp"], _G["att_yaw_ki"], _G["att_yaw_kd"]
_TILT, _ACC, _VLO, _VHI, _CRUISE = (_G["tilt_max_deg"], _G["acc_xy_max_m_s2"], _G["v_trans_lo_m_s"],
                                    _G["v_trans_hi_m_s"], _G["cruise_pitch_deg"])  # fmt: skip
_DEG = math.pi / 180.0  # np.radians' factor


@nb.njit(cache=True)
def _clip(x, lo, hi):
    return lo if x < lo else (hi if x > hi else x)  # np.clip of one float (NaN stays NaN)


@nb.njit(cache=True)
def _pid_step(pos, R, vb, w, tgt, prev, has_prev, gains, i_pos, i_att, v_target, dt, m, J, gamma_max, geo,
              trim_correction, v_out, cmd):  # fmt: skip
    """One control period of the class docstring's two loops and the mixer, per vehicle (compiled).

    Updates ``i_pos``, ``i_att`` and ``v_target`` in place; writes the vehicles' NED velocities to
    ``v_out`` and the commands (before the land detector and the final clip) to ``cmd``.
    """
    kp, ki, kd = np.empty(3), np.empty(3), np.empty(3)
    f = np.empty(3)
    Rd = np.empty((3, 3))
    e_att = np.empty(3)
    for i in range(pos.shape[0]):
        g = gains[0] if gains.shape[0] == 1 else gains[i]
        for j in range(3):
            v_out[i, j] = R[i, j, 0] * vb[i, 0] + R[i, j, 1] * vb[i, 1] + R[i, j, 2] * vb[i, 2]
        # target velocity (feed-forward), first-order filtered difference, 50 ms
        if has_prev:
            for j in range(3):
                raw = _clip((tgt[i, j] - prev[i, j]) / dt, -30.0, 30.0)
                v_target[i, j] += (dt / (0.05 + dt)) * (raw - v_target[i, j])
        # ---- outer loop: three position PIDs -> acceleration demand (NED)
        kp[0], kp[1], kp[2] = g[_XY_KP], g[_XY_KP], g[_Z_KP]
        ki[0], ki[1], ki[2] = g[_XY_KI], g[_XY_KI], g[_Z_KI]
        kd[0], kd[1], kd[2] = g[_XY_KD], g[_XY_KD], g[_Z_KD]
        a = np.empty(3)
        for j in range(3):
            e = tgt[i, j] - pos[i, j]
            ilim = 2.0 / max(ki[j], 1e-6)  # the integral term is at most 2 m/s^2
            i_pos[i, j] = _clip(i_pos[i, j] + e * dt, -ilim, ilim)
            a[j] = kp[j] * e + ki[j] * i_pos[i, j] + kd[j] * (g[_VFF] * v_target[i, j] - v_out[i, j])
        axy = math.hypot(a[0], a[1])
        s = g[_ACC] / (1e-9 if axy < 1e-9 else axy)  # np.minimum / np.maximum: NaN stays NaN
        s = 1.0 if s > 1.0 else s
        a[0] *= s
        a[1] *= s
        a[2] = _clip(a[2], -0.8 * G, 0.6 * G)
        f[0], f[1], f[2] = a[0], a[1], a[2] - G  # specific force the rotors must give, NED
        # ---- references: transition schedule (yaw held north: heading frame = NED)
        alpha_f = math.atan2(f[0], -f[2])
        u = _clip((v_out[i, 0] - g[_VLO]) / (g[_VHI] - g[_VLO]), 0.0, 1.0)
        beta = u * u * (3.0 - 2.0 * u)
        tmax = g[_TILT] * _DEG
        theta_d = _clip(beta * (g[_CRUISE] * _DEG) - (1.0 - beta) * alpha_f, -tmax, tmax)
        gamma_d = _clip(alpha_f + theta_d, -gamma_max, gamma_max)
        phi_d = _clip(math.atan2(f[1], math.hypot(f[0], f[2])), -tmax, tmax)
        # thrust: project the demand on the rotor force direction at the actual attitude
        sg, cg = math.sin(gamma_d), math.cos(gamma_d)
        proj = 0.0
        for j in range(3):
            d_ned = R[i, j, 0] * sg + R[i, j, 1] * 0.0 + R[i, j, 2] * -cg
            proj += f[j] * d_ned
        thrust = m * _clip(proj, 0.15 * G, 3.0 * G)
        # ---- inner loop: three attitude PIDs (geometric error), rate damping
        cr, sr, cp, sp = math.cos(phi_d), math.sin(phi_d), math.cos(theta_d), math.sin(theta_d)
        Rd[0, 0], Rd[0, 1], Rd[0, 2] = cp, sp * sr, sp * cr
        Rd[1, 0], Rd[1, 1], Rd[1, 2] = 0.0, cr, -sr
        Rd[2, 0], Rd[2, 1], Rd[2, 2] = -sp, cp * sr, cp * cr
        # E = Rd^T R - R^T Rd; e_att = 0.5 (E21, E02, E10)
        for j, (r, c) in enumerate(((2, 1), (0, 2), (1, 0))):
            x = Rd[0, r] * R[i, 0, c] + Rd[1, r] * R[i, 1, c] + Rd[2, r] * R[i, 2, c]
            y = R[i, 0, r] * Rd[0, c] + R[i, 1, r] * Rd[1, c] + R[i, 2, r] * Rd[2, c]
            e_att[j] = 0.5 * (x - y)
        kpa = (g[_RP_KP], g[_RP_KP], g[_Y_KP])
        kia = (g[_RP_KI], g[_RP_KI], g[_Y_KI])
        kda = (g[_RP_KD], g[_RP_KD], g[_Y_KD])
        alpha = np.empty(3)
        for j in range(3):
            i_att[i, j] = _clip(i_att[i, j] + e_att[j] * dt, -0.3, 0.3)
            alpha[j] = -kpa[j] * e_att[j] - kia[j] * i_att[i, j] - kda[j] * w[i, j]
        jw0, jw1, jw2 = J[0] * w[i, 0], J[1] * w[i, 1], J[2] * w[i, 2]
        mx = J[0] * alpha[0] + (w[i, 1] * jw2 - w[i, 2] * jw1)
        my = J[1] * alpha[1] + (w[i, 2] * jw0 - w[i, 0] * jw2)
        mz = J[2] * alpha[2] + (w[i, 0] * jw1 - w[i, 1] * jw0)
        mix_row(thrust, gamma_d, mx, my, mz, geo, cmd[i])
        for j in range(5):
            cmd[i, j] += trim_correction[j]


# Compile (or load from numba's cache) now, at import, not in the first control tick of a flight.
def _warm() -> None:
    z3, z = np.zeros((1, 3)), np.zeros((1, 3))
    gains = np.array([[getattr(PIDGains(), f.name) for f in fields(PIDGains)]])
    geo = np.array([0.1, 0.1, 0.1, 0.01, 1.0, 1.0, -1.0, 10.0, -1.0, 1.0, 0.5])
    R = np.zeros((1, 3, 3))
    R[0] = np.eye(3)
    _pid_step(z3, R, z3.copy(), z3.copy(), z3.copy(), z, False, gains, z.copy(), z.copy(), z.copy(), 0.01,
              1.0, np.ones(3), 1.0, geo, np.zeros(5), np.empty((1, 3)), np.empty((1, 5)))  # fmt: skip


_warm()
