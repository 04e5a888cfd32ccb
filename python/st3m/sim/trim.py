"""Trim: equilibrium inputs and attitude, solved numerically on the simulator's own physics.

* :func:`hover_trim` - hover at rest at a given mean rear-rotor tilt ``mu``
  (the paper's goal: "maintain in-flight equilibrium in any given rotor tilt
  angle"). Unknowns: pitch, roll, the three rotor speeds and the differential
  tilt ``delta`` (``mu_1 = mu + delta``, ``mu_2 = mu - delta``), which the
  correct rotor model needs to cancel the front rotor's reaction torque.
  With the paper's rotor model the tilt is common (``delta = 0``) and is itself
  the unknown: the model only has an equilibrium at the paper's ``mu_trim``.
* :func:`cruise_trim` - steady level flight at a given airspeed with the right
  rotor at a fixed tilt (default: 5 deg short of full forward); unknowns: pitch,
  rotor speeds and the left rotor's tilt.
* :func:`paper_closed_form` - the paper's analytic hover trim (Eq. 5).

Residuals are the rigid-body accelerations from :func:`st3m.sim.dynamics.derivative`,
so trim and simulation can never disagree. The solver is damped Newton with a
finite-difference Jacobian evaluated as one batched call.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace

import numpy as np

from st3m.errors import St3mError
from st3m.sim import dynamics as D
from st3m.sim.frames import quat_from_euler
from st3m.sim.params import G, VehicleParams
from st3m.sim.ptable import SimOptions, build_ptable

__all__ = ["Trim", "hover_trim", "cruise_trim", "paper_closed_form", "trim_state"]


@dataclass(frozen=True)
class Trim:
    """An equilibrium. Angles in rad, speeds in rad/s, throttle as fractions of omega_max."""

    kind: str  # "hover" or "cruise"
    roll: float
    pitch: float
    airspeed_m_s: float
    omega: tuple[float, float, float]
    mu: tuple[float, float]
    throttle: tuple[float, float, float]
    residual: float  # max |acceleration| left, m/s^2 or rad/s^2
    iterations: int

    @property
    def command(self) -> np.ndarray:
        """The (5,) actuator command (throttle_1..3, tilt_1..2) that holds this trim."""
        return np.array([*self.throttle, *self.mu])

    def to_dict(self) -> dict:
        d = asdict(self)
        d["roll_deg"] = math.degrees(self.roll)
        d["pitch_deg"] = math.degrees(self.pitch)
        d["mu_deg"] = [math.degrees(m) for m in self.mu]
        return d


def trim_state(vehicle: VehicleParams, trim: Trim, position=(0.0, 0.0, -10.0)) -> np.ndarray:
    """(1, 18) state at the trim: attitude, body velocity for the airspeed, actuators settled."""
    x = D.hover_state(1, position)
    x[0, 6:10] = quat_from_euler(trim.roll, trim.pitch, 0.0)
    # level flight along north: v_body = R^T (V, 0, 0)
    cp, sp = math.cos(trim.pitch), math.sin(trim.pitch)
    cr, sr = math.cos(trim.roll), math.sin(trim.roll)
    v = trim.airspeed_m_s
    x[0, 3:6] = [v * cp, v * sp * sr, v * sp * cr]
    x[0, 13:16] = trim.omega
    x[0, 16:18] = trim.mu
    return x


def _solve(
    unpack: Callable[[np.ndarray], np.ndarray],
    z0: np.ndarray,
    ptable: np.ndarray,
    rows: slice | list[int],
    tol: float = 1e-11,
    max_iter: int = 100,
) -> tuple[np.ndarray, float, int]:
    """Damped Newton on residual(z) = derivative(unpack(z))[rows]."""
    n = z0.size
    z = z0.astype(np.float64).copy()
    eps = 1e-7 * np.maximum(1.0, np.abs(z))

    def residual_batch(zs: np.ndarray) -> np.ndarray:
        states = np.concatenate([unpack(zi) for zi in zs])
        dx, _ = D.derivative(states, np.repeat(ptable, len(zs), axis=0))
        return dx[:, rows]

    r = residual_batch(z[None])[0]
    for it in range(1, max_iter + 1):
        if not np.isfinite(r).all():  # overflowed: Newton cannot recover (the caller refuses it)
            return z, math.nan, it - 1
        if np.max(np.abs(r)) < tol:
            return z, float(np.max(np.abs(r))), it - 1
        zs = np.repeat(z[None], n, axis=0) + np.diag(eps)
        jac = ((residual_batch(zs) - r[None]) / eps[:, None]).T
        try:
            dz = -np.linalg.lstsq(jac, r, rcond=None)[0]
        except np.linalg.LinAlgError:
            break
        lam = 1.0
        while lam > 1e-4:
            z_new = z + lam * dz
            r_new = residual_batch(z_new[None])[0]
            if np.max(np.abs(r_new)) < np.max(np.abs(r)) or lam < 2e-4:
                break
            lam *= 0.5
        z, r = z_new, r_new
    return z, float(np.max(np.abs(r))), max_iter


_ACC_ROWS = [3, 4, 5, 10, 11, 12]  # dv/dt and domega/dt


def _air_options(options: SimOptions | None) -> SimOptions:
    # trim is an in-flight equilibrium: never on the ground
    return replace(options or SimOptions(), ground=False)


def hover_trim(vehicle: VehicleParams, options: SimOptions | None = None, mu: float | None = None) -> Trim:
    """Hover equilibrium at mean tilt ``mu`` (rad).

    ``mu=None``: with the paper's rotor model, solve for the paper's tilt;
    otherwise use the vehicle's ``servo.hover_mu``. The paper's model has an
    equilibrium only at its own tilt, so a given ``mu`` with it is refused.
    """
    opts = _air_options(options)
    P = build_ptable(vehicle, opts, 1)
    omax = vehicle.rotor.omega_max_rad_s
    w0 = math.sqrt(vehicle.weight_n / (3 * vehicle.k_f))
    if not math.isfinite(w0):  # the solver would only spin on NaN
        raise _overflow("hover", math.nan, (w0, w0, w0))
    paper = opts.paper_rotor_model
    if paper and mu is not None:
        mu_trim = paper_closed_form(vehicle)["mu"]
        raise St3mError(
            f"the paper's idealised rotor model has a hover equilibrium only at its own tilt mu_trim = "
            f"{math.degrees(mu_trim):.2f} deg (Eq. 5), which the trim solves for: drop the tilt (--mu) to "
            f"get it, or drop the paper model (--paper) to hover the full model at "
            f"{math.degrees(float(mu)):.1f} deg"
        )
    if paper:
        # unknowns: roll, pitch, W1, W2, W3, mu (common tilt)
        def unpack(z):
            x = D.hover_state(1)
            x[0, 6:10] = quat_from_euler(z[0], z[1], 0.0)
            x[0, 13:16] = z[2:5]
            x[0, 16:18] = z[5]
            return x

        z, res, it = _solve(unpack, np.array([0.0, 0.0, w0, w0, w0, 0.0]), P, _ACC_ROWS)
        roll, pitch, omega, mus = z[0], z[1], z[2:5], (z[5], z[5])
    else:
        mu_bar = vehicle.servo.hover_mu if mu is None else float(mu)
        if not vehicle.servo.mu_min <= mu_bar <= vehicle.servo.mu_max:
            raise St3mError(
                f"tilt {math.degrees(mu_bar):.1f} deg is outside the servo travel "
                f"{vehicle.servo.mu_min_deg}..{vehicle.servo.mu_max_deg} deg"
            )

        def unpack(z):
            x = D.hover_state(1)
            x[0, 6:10] = quat_from_euler(z[0], z[1], 0.0)
            x[0, 13:16] = z[2:5]
            x[0, 16] = mu_bar + z[5]
            x[0, 17] = mu_bar - z[5]
            return x

        z0 = np.array([0.0, mu_bar * 0.5, w0, w0, w0, 0.0])
        z, res, it = _solve(unpack, z0, P, _ACC_ROWS)
        roll, pitch, omega, mus = z[0], z[1], z[2:5], (mu_bar + z[5], mu_bar - z[5])
    return _finish("hover", vehicle, roll, pitch, 0.0, omega, mus, res, it, omax)


def cruise_trim(
    vehicle: VehicleParams,
    airspeed: float,
    options: SimOptions | None = None,
    mu_right: float | None = None,
) -> Trim:
    """Steady, level, wings-level flight north at ``airspeed`` (m/s) in still air."""
    opts = _air_options(options)
    if not opts.wing:
        raise St3mError("cruise trim needs the wing model (SimOptions.wing=True)")
    if not math.isfinite(airspeed) or airspeed <= 0:
        raise St3mError(f"airspeed must be a finite number > 0 m/s, got {airspeed}")
    P = build_ptable(vehicle, opts, 1)
    # default: right rotor 5 deg short of full forward, leaving the left room to balance yaw/roll
    mu1 = vehicle.servo.mu_max - math.radians(5.0) if mu_right is None else float(mu_right)

    def unpack(z):
        x = D.hover_state(1)
        pitch = z[0]
        x[0, 6:10] = quat_from_euler(0.0, pitch, 0.0)
        x[0, 3:6] = [airspeed * math.cos(pitch), 0.0, airspeed * math.sin(pitch)]
        x[0, 13:16] = z[1:4]
        x[0, 16] = mu1
        x[0, 17] = z[4]
        return x

    w_guess = 0.3 * vehicle.rotor.omega_max_rad_s
    z0 = np.array([math.radians(3.0), 0.2 * w_guess, w_guess, w_guess, mu1 - 0.02])
    # dv/dt x, z and domega/dt x, y, z (the lateral force is identically zero)
    z, res, it = _solve(unpack, z0, P, [3, 5, 10, 11, 12])
    return _finish("cruise", vehicle, 0.0, z[0], airspeed, z[1:4], (mu1, z[4]), res, it,
                   vehicle.rotor.omega_max_rad_s)  # fmt: skip


def _overflow(kind: str, res: float, omega) -> St3mError:
    return St3mError(
        f"{kind} trim failed: the solver produced a non-finite result (residual {res}, rotor speeds "
        f"{tuple(omega)}): the vehicle's numbers overflow the physics; give mass_kg, omega_max_rad_s and "
        "thrust_to_weight as SI values of a real airframe (see the default vehicle file)"
    )


def _finish(kind, vehicle, roll, pitch, airspeed, omega, mus, res, it, omax) -> Trim:
    omega = tuple(float(w) for w in omega)
    solution = [roll, pitch, *omega, *mus]
    if not math.isfinite(res) or not all(math.isfinite(float(v)) for v in solution):
        raise _overflow(kind, res, omega)
    if res > 1e-6:
        raise St3mError(
            f"{kind} trim did not converge (residual {res:.2e}): this vehicle has no such equilibrium"
            " within reach; check thrust_to_weight, geometry and the requested tilt/airspeed"
        )
    if min(omega) < 0:
        raise St3mError(f"{kind} trim needs a negative rotor speed {omega}: not reachable by this airframe")
    thr = tuple(w / omax for w in omega)
    if max(thr) > 1.0:
        raise St3mError(f"{kind} trim needs throttle {max(thr):.2f} > 1: not enough thrust")
    for m in mus:
        if not vehicle.servo.mu_min - 1e-9 <= m <= vehicle.servo.mu_max + 1e-9:
            raise St3mError(f"{kind} trim needs tilt {math.degrees(m):.1f} deg, outside the servo travel")
    return Trim(kind, float(roll), float(pitch), float(airspeed), omega,
                (float(mus[0]), float(mus[1])), thr, res, it)  # fmt: skip


def paper_closed_form(vehicle: VehicleParams) -> dict[str, float]:
    """The paper's Eq. (5): theta_trim, mu_trim and Omega_1..3 at trim (rad, rad/s)."""
    l1, l2, l3 = vehicle.geometry.l1_m, vehicle.geometry.l2_m, vehicle.geometry.l3_m
    kf, km, m = vehicle.k_f, vehicle.k_m, vehicle.m
    theta = math.atan(l2 * km / (l3 * (l1 + l2) * kf))
    mu = math.atan(l2 * km / (l1 * l3 * kf))
    w1 = math.sqrt(l2 * G * m / ((l1 + l2) * kf) * math.cos(theta))
    w2 = math.sqrt(l1 * G * m / (2 * (l1 + l2) * kf) * math.cos(theta) / math.cos(mu))
    return {"phi": 0.0, "theta": theta, "mu": mu, "omega_1": w1, "omega_2": w2, "omega_3": w2}
