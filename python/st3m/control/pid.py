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

import numpy as np

from st3m.control.land import LAND_HEIGHT_M
from st3m.control.land import landed as land_detector
from st3m.control.mixer import MixerGeometry, mix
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


def _smoothstep3(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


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
        pos = np.asarray(state.pos)
        n = pos.shape[0]
        if self.n != n:
            self.reset(n)
        dt = self.dt
        k = lambda name: self.gain(name, n)  # noqa: E731
        R = rotmat(state.quat)
        v = np.einsum("nij,nj->ni", R, state.vel_body)
        w = np.asarray(state.omega)
        tgt = np.asarray(targets, dtype=np.float64)
        # target velocity (feed-forward), first-order filtered difference, 50 ms
        if self.prev_target is not None:
            raw = (tgt - self.prev_target) / dt
            raw = np.clip(raw, -30.0, 30.0)
            self.v_target += (dt / (0.05 + dt)) * (raw - self.v_target)
        self.prev_target = tgt.copy()

        # ---- outer loop: three position PIDs -> acceleration demand (NED)
        e = tgt - pos
        kp = np.stack([k("pos_xy_kp"), k("pos_xy_kp"), k("pos_z_kp")], 1)
        ki = np.stack([k("pos_xy_ki"), k("pos_xy_ki"), k("pos_z_ki")], 1)
        kd = np.stack([k("pos_xy_kd"), k("pos_xy_kd"), k("pos_z_kd")], 1)
        ilim = 2.0 / np.maximum(ki, 1e-6)  # the integral term is at most 2 m/s^2
        self.i_pos = np.clip(self.i_pos + e * dt, -ilim, ilim)
        a = kp * e + ki * self.i_pos + kd * (k("vel_ff")[:, None] * self.v_target - v)
        axy = np.hypot(a[:, 0], a[:, 1])
        s = np.minimum(1.0, k("acc_xy_max_m_s2") / np.maximum(axy, 1e-9))
        a[:, 0:2] *= s[:, None]
        a[:, 2] = np.clip(a[:, 2], -0.8 * G, 0.6 * G)
        f = a - np.array([0.0, 0.0, G])  # specific force the rotors must give, NED

        # ---- references: transition schedule (yaw held north: heading frame = NED)
        f_fwd, f_right, f_down = f[:, 0], f[:, 1], f[:, 2]
        alpha_f = np.arctan2(f_fwd, -f_down)
        beta = _smoothstep3((v[:, 0] - k("v_trans_lo_m_s")) / (k("v_trans_hi_m_s") - k("v_trans_lo_m_s")))
        tmax = np.radians(k("tilt_max_deg"))
        theta_d = np.clip(beta * np.radians(k("cruise_pitch_deg")) - (1.0 - beta) * alpha_f, -tmax, tmax)
        gamma_d = np.clip(alpha_f + theta_d, -self.geo.gamma_max, self.geo.gamma_max)
        phi_d = np.clip(np.arctan2(f_right, np.hypot(f_fwd, f_down)), -tmax, tmax)
        # thrust: project the demand on the rotor force direction at the actual attitude
        sg, cg = np.sin(gamma_d), np.cos(gamma_d)
        d_body = np.stack([sg, np.zeros(n), -cg], 1)
        d_ned = np.einsum("nij,nj->ni", R, d_body)
        thrust = self.m * np.clip(np.sum(f * d_ned, axis=1), 0.15 * G, 3.0 * G)

        # ---- inner loop: three attitude PIDs (geometric error), rate damping
        Rd = _rot_rp(phi_d, theta_d)
        E = np.einsum("nji,njk->nik", Rd, R) - np.einsum("nji,njk->nik", R, Rd)
        e_att = 0.5 * np.stack([E[:, 2, 1], E[:, 0, 2], E[:, 1, 0]], 1)
        kpa = np.stack([k("att_rp_kp"), k("att_rp_kp"), k("att_yaw_kp")], 1)
        kia = np.stack([k("att_rp_ki"), k("att_rp_ki"), k("att_yaw_ki")], 1)
        kda = np.stack([k("att_rp_kd"), k("att_rp_kd"), k("att_yaw_kd")], 1)
        self.i_att = np.clip(self.i_att + e_att * dt, -0.3, 0.3)
        alpha = -kpa * e_att - kia * self.i_att - kda * w
        Jw = self.J * w
        moments = self.J * alpha + np.cross(w, Jw)
        cmd = mix(thrust, gamma_d, moments, self.geo) + self.trim_correction
        # landed (PX4's land detector, simplified): idle the motors, clear the integrators
        landed = land_detector(
            tgt, pos, v, self.v_target, self.vehicle.geometry.gear_height_m, self.land_height_m
        )
        if landed.any():
            cmd[landed, 0:3] = 0.0
            cmd[landed, 3:5] = self.trim_command[3:5]
            self.i_pos[landed] = 0.0
            self.i_att[landed] = 0.0
        lo = np.array([0.0, 0.0, 0.0, self.geo.mu_min, self.geo.mu_min])
        hi = np.array([1.0, 1.0, 1.0, self.geo.mu_max, self.geo.mu_max])
        return np.clip(cmd, lo, hi)


def _rot_rp(roll: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """(N,) roll, pitch (yaw 0) -> (N, 3, 3) body->NED rotations (ZYX Euler)."""
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    n = roll.shape[0]
    R = np.empty((n, 3, 3))
    R[:, 0, 0] = cp
    R[:, 0, 1] = sp * sr
    R[:, 0, 2] = sp * cr
    R[:, 1, 0] = 0.0
    R[:, 1, 1] = cr
    R[:, 1, 2] = -sr
    R[:, 2, 0] = -sp
    R[:, 2, 1] = cp * sr
    R[:, 2, 2] = cp * cr
    return R
