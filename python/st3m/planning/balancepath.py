"""BalancePath: a trajectory T -> the hover-target sequence L the policy chases (paper Alg. 2, Stage II).

The paper cites BalancePath without details; this is our design. See
``docs/balancepath.md`` for the derivation and the tuning advice.

Problem (paper Eq. 1). Hover targets ``L_j`` are released every ``period_s``
(``dtau``). Target j carries the velocity ``V_j = (L_{j+1} - L_j) / dtau`` of
the moving hover point, its acceleration ``A_j = (V_j - V_{j-1}) / dtau`` and
the attitude a vehicle hovering on it needs, the thrust direction
``b_j = unit(A_j - g e_z)`` (NED, e_z down). Its angular velocity ``W_j`` is
the rotation taking ``b_j`` to ``b_{j+1}`` divided by ``dtau``. The
constraints are

* spacing ``|L_{j+1} - L_j| <= K`` (the policy was trained on targets that
  jump by at most K),
* ``|V_{j+1} - V_j| <= eps1`` and ``|W_{j+1} - W_j| <= eps2``,

and the cost trades tracking error against time.

Algorithm
---------
1. **Lead.** The hover chaser lags a moving target (a hover policy is a
   position regulator). BalancePath therefore aims the targets at the
   reference *ahead* of the current reference time: ``R(tau) = T(tau + h(tau))``
   where ``h`` is the largest lead ``<= lead_s`` with ``|T(tau+h) - T(tau)| <= K``.
   ``lead_s`` is the trade-off knob: 0 puts the targets on the reference
   (largest lag, longest time to finish); larger leads remove the lag at
   speed but cut corners and overshoot stops.
2. **Constraint filter.** L follows R through a per-axis, jerk-limited,
   critically damped tracking filter (PD on R with R's velocity and
   acceleration fed forward, natural frequency ``omega_n``). Per axis the
   velocity step is clamped to ``eps1 / sqrt 3``, the spacing to
   ``K / sqrt 3`` (so the vector bounds hold), and the acceleration step to
   ``sin(eps2 / 2 * dtau) |A_j - g e_z| / sqrt 3``, which bounds the turn of
   the thrust direction per step and so ``|W_j| <= eps2 / 2``: a sufficient
   condition for ``|W_{j+1} - W_j| <= eps2``. A speed cap ``K / dtau`` is kept
   with a braking invariant (at every step, braking the acceleration at the
   minimum jerk keeps the speed under the cap), so a clamp never forces a
   later violation. The constraints therefore hold *by construction* for any
   input trajectory, including steps; ``tests/test_balancepath_props.py``
   checks them on random trajectories with hypothesis. They cover the planned L;
   the runtime gate below changes the speed along L when a vehicle lags, and
   is not bound by them (``docs/balancepath.md`` gives the measured effect).
3. **Settle.** After the reference ends, the filter runs until L rests within
   1 cm of the end point (at most ``settle_max_s``).

Runtime. :class:`BalancePlanner` plays L back at the 100 Hz control rate,
interpolating linearly between consecutive targets, on a schedule clock per
vehicle that runs at real time while the vehicle is within ``gate * K`` of
its target and slows linearly to a stop at ``K`` (the policy never sees a
target further away than it was trained on; a slow vehicle costs time, not a
far target). ``target(t, position)`` returns the target and whether the
schedule is finished.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Protocol

import numba as nb
import numpy as np

from st3m.errors import St3mError
from st3m.planning.interp import _interp3, interp3
from st3m.planning.trajectories import Trajectory
from st3m.sim.params import G

__all__ = [
    "BalanceConfig",
    "HoverTargets",
    "BalancePlanner",
    "balance_path",
    "eq1_quantities",
    "config_for",
    "PlannerSettings",
    "FlownWithPlanner",
]

_S3 = math.sqrt(3.0)


@dataclass(frozen=True)
class BalanceConfig:
    """Parameters of :func:`balance_path` (units in the names)."""

    K_m: float = 10.0  # max spacing between consecutive targets, max lead distance, runtime gate distance
    eps1_m_s: float = 0.7  # max |V_{j+1} - V_j| between consecutive targets
    eps2_rad_s: float = 2.0  # max |W_{j+1} - W_j| between consecutive targets
    period_s: float = 0.1  # dtau, time between consecutive hover targets
    lead_s: float = 0.6  # trade-off: how far ahead (in trajectory time) the targets aim
    omega_n_rad_s: float = 1.5  # bandwidth of the constraint filter
    gate: float = 0.5  # runtime: full schedule speed within gate*K of the target, stop at K
    settle_max_s: float = 30.0  # extra time after the reference ends for L to come to rest

    def __post_init__(self) -> None:
        checks = [
            (self.K_m > 0, "K_m must be > 0 m"),
            (self.eps1_m_s > 0, "eps1_m_s must be > 0 m/s"),
            (self.eps2_rad_s > 0, "eps2_rad_s must be > 0 rad/s"),
            (0 < self.period_s <= 2.0, "period_s must be in (0, 2] s"),
            (self.lead_s >= 0, "lead_s must be >= 0 s"),
            (self.omega_n_rad_s > 0, "omega_n_rad_s must be > 0 rad/s"),
            (0 <= self.gate < 1, "gate must be in [0, 1)"),
            (self.settle_max_s >= 0, "settle_max_s must be >= 0 s"),
            (
                0.5 * self.eps2_rad_s * self.period_s < 0.5 * math.pi,
                f"eps2_rad_s * period_s / 2 (the thrust direction's largest turn per target) must be "
                f"< pi/2 rad, got {0.5 * self.eps2_rad_s * self.period_s:.3g}; lower eps2_rad_s or period_s",
            ),
            (
                self.eps1_m_s / self.period_s <= 0.8 * G,
                f"eps1_m_s / period_s (the largest target acceleration) must be <= 0.8 g = {0.8 * G:.2f} "
                "m/s^2 so the hover attitude stays defined; lower eps1_m_s or raise period_s",
            ),
        ]
        for ok, msg in checks:
            if not ok:
                raise St3mError(f"BalancePath: {msg}")

    @property
    def a_max_axis(self) -> float:
        """m/s^2, per-axis acceleration bound implied by eps1."""
        return self.eps1_m_s / (_S3 * self.period_s)

    @property
    def v_max_axis(self) -> float:
        """m/s, per-axis speed bound implied by the spacing K."""
        return self.K_m / (_S3 * self.period_s)

    @property
    def jerk_min_axis(self) -> float:
        """m/s^3, per-axis jerk always allowed by eps2 (worst-case |A - g e_z| = g - |A|max)."""
        a_vec = self.eps1_m_s / self.period_s
        return math.sin(0.5 * self.eps2_rad_s * self.period_s) * (G - a_vec) / (_S3 * self.period_s)


@dataclass(frozen=True)
class HoverTargets:
    """The planned path L: target j is ``pos[j]`` (m, NED) at schedule time ``tau[j]`` (s)."""

    tau: np.ndarray  # (M,)
    pos: np.ndarray  # (M, 3)
    ref_time: np.ndarray  # (M,) trajectory time each target aims at (tau + lead)
    config: BalanceConfig = field(default_factory=BalanceConfig)

    @property
    def duration(self) -> float:
        return float(self.tau[-1])

    def __len__(self) -> int:
        return int(self.tau.size)


def eq1_quantities(pos: np.ndarray, dtau: float) -> dict[str, np.ndarray]:
    """Eq. 1 quantities of a target sequence (M, 3) at period dtau.

    Returns ``spacing`` (M-1,) m, ``dv`` (M-2,) m/s = |V_{j+1} - V_j|, and
    ``dw`` (M-3,) rad/s = |W_{j+1} - W_j| with W the thrust-direction rotation
    rate (a vector: axis times angle per dtau).
    """
    p = np.asarray(pos, dtype=np.float64)
    v = np.diff(p, axis=0) / dtau
    a = np.diff(v, axis=0) / dtau
    w = a - np.array([0.0, 0.0, G])
    b = w / np.linalg.norm(w, axis=1, keepdims=True)
    cross = np.cross(b[:-1], b[1:])
    s = np.linalg.norm(cross, axis=1)
    c = np.sum(b[:-1] * b[1:], axis=1)
    ang = np.arctan2(s, c)
    axis = np.where(s[:, None] > 1e-15, cross / np.maximum(s, 1e-300)[:, None], 0.0)
    W = axis * (ang / dtau)[:, None]
    return {
        "spacing": np.linalg.norm(np.diff(p, axis=0), axis=1),
        "dv": np.linalg.norm(np.diff(v, axis=0), axis=1),
        "dw": np.linalg.norm(np.diff(W, axis=0), axis=1),
    }


def _lead(traj: Trajectory, tau: np.ndarray, lead: float, K: float) -> np.ndarray:
    """(M,) largest lead h <= lead on a grid with |T(tau + h') - T(tau)| <= K for all grid h' <= h."""
    if lead <= 0:
        return np.zeros_like(tau)
    hs = np.linspace(0.0, lead, 25)
    p0 = traj.at(tau)
    ok = np.ones(tau.shape, dtype=bool)
    h = np.zeros_like(tau)
    for hi in hs[1:]:
        ok &= np.linalg.norm(traj.at(tau + hi) - p0, axis=1) <= K
        h = np.where(ok, hi, h)
    return h


def _peak_over(v: np.ndarray, a: np.ndarray, jd: float, dtau: float) -> np.ndarray:
    """Largest velocity reached from (v, a) if the acceleration is then braked by jd per step."""
    n = np.floor(np.maximum(a, 0.0) / jd)
    return v + dtau * (n * a - jd * n * (n + 1) / 2)


def balance_path(traj: Trajectory, config: BalanceConfig | None = None, **overrides: float) -> HoverTargets:
    """Plan the hover targets L for ``traj`` (see the module docstring); keyword overrides edit the config."""
    cfg = config or BalanceConfig()
    if overrides:
        from dataclasses import replace

        cfg = replace(cfg, **overrides)
    dt = cfg.period_s
    n_ref = int(math.ceil(traj.duration / dt)) + 1
    n_max = n_ref + int(math.ceil(cfg.settle_max_s / dt))
    tau = np.arange(n_max + 3) * dt
    h = _lead(traj, tau, cfg.lead_s, cfg.K_m)
    s = np.minimum(tau + h, traj.duration)
    R = traj.at(s)  # (M, 3) what the targets aim at
    vmax, amax = cfg.v_max_axis, cfg.a_max_axis
    jmin = cfg.jerk_min_axis * dt  # per-step acceleration change always allowed
    jd = jmin
    wn, zeta = cfg.omega_n_rad_s, 1.0
    gz = np.array([0.0, 0.0, G])
    sin_w = math.sin(0.5 * cfg.eps2_rad_s * dt)

    P = np.empty((n_max, 3))
    P[0] = traj.at(0.0)
    p = P[0].copy()
    v = np.zeros(3)
    a = np.zeros(3)
    m = n_max
    for j in range(n_max - 1):
        jm = max(j - 1, 0)
        v_ref = np.clip((R[j + 1] - R[j]) / dt, -vmax, vmax)
        a_ref = np.clip((R[j + 1] - 2 * R[j] + R[jm]) / (dt * dt), -amax, amax)
        # cascaded braking laws (time-optimal shape, linear near zero): position -> velocity -> acceleration
        e = R[j] - p  # P[j] against R[j]; the velocity feed-forward carries it to R[j + 1]
        v_des = v_ref + np.sign(e) * np.minimum(wn * np.abs(e), np.sqrt(2.0 * 0.5 * amax * np.abs(e)))
        ev = v_des - v
        jb = 0.5 * jmin / dt
        a_des = a_ref + np.sign(ev) * np.minimum(2.0 * zeta * wn * np.abs(ev), np.sqrt(2.0 * jb * np.abs(ev)))
        # jerk bound from eps2: the thrust direction turns by at most eps2/2 * dt per step
        jstep = max(jmin, sin_w * float(np.linalg.norm(a - gz)) / _S3)
        a_new = np.clip(np.clip(a_des, a - jstep, a + jstep), -amax, amax)
        # speed cap K/dtau with the braking invariant (per axis, both signs)
        v_new = v + a_new * dt
        up = _peak_over(v_new, a_new, jd, dt) > vmax
        lo = -_peak_over(-v_new, -a_new, jd, dt) < -vmax
        if up.any() or lo.any():
            a_new = np.where(up, a - jd, np.where(lo, a + jd, a_new))
            a_new = np.clip(a_new, -amax, amax)
            v_new = v + a_new * dt
        v_new = np.clip(v_new, -vmax, vmax)  # numerically idle: the invariant keeps it inside
        a = (v_new - v) / dt
        v = v_new
        p = p + v * dt
        P[j + 1] = p
        if j + 1 >= n_ref and np.all(np.abs(p - R[j + 1]) < 0.01 / _S3) and np.all(np.abs(v) < 0.01):
            m = j + 2
            break
    return HoverTargets(tau=tau[:m].copy(), pos=P[:m].copy(), ref_time=s[:m].copy(), config=cfg)


class BalancePlanner:
    """Runtime playback of L for N vehicles at the control rate.

    ``target(t, position)``: ``position`` (3,) or (N, 3) m NED at time ``t``
    (s, non-decreasing between calls) -> ``(target, finished)`` of the same
    leading shape: the hover target (m, NED) and whether that vehicle's
    schedule has reached the last target.
    """

    def __init__(self, targets: HoverTargets, trajectory: Trajectory | None = None) -> None:
        self.L = targets
        self.trajectory = trajectory
        self.K = targets.config.K_m
        self.gate = targets.config.gate
        self.clock: np.ndarray | None = None
        self._t_last: float | None = None
        # the schedule as the compiled lookups take it (checked once here, not every tick)
        self._tau = np.ascontiguousarray(targets.tau, dtype=np.float64)
        self._pos = np.ascontiguousarray(targets.pos, dtype=np.float64)
        if self._tau.ndim != 1 or self._tau.size == 0 or self._pos.shape != (self._tau.size, 3):
            raise St3mError(f"hover targets need K >= 1 times and (K, 3) positions, got {self._tau.shape} "
                            f"and {self._pos.shape}")  # fmt: skip

    @classmethod
    def plan(cls, traj: Trajectory, config: BalanceConfig | None = None) -> BalancePlanner:
        return cls(balance_path(traj, config), traj)

    def reset(self) -> None:
        self.clock = None
        self._t_last = None

    def at(self, tau: np.ndarray) -> np.ndarray:
        """(...,) schedule times -> (..., 3) targets, linear between consecutive L_j."""
        return interp3(tau, self.L.tau, self.L.pos)  # = np.interp per axis, in one compiled call

    def target(self, t: float, position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pos = np.asarray(position, dtype=np.float64)
        single = pos.ndim == 1
        p = pos.reshape(-1, 3)
        n = p.shape[0]
        if self.clock is None or self.clock.shape[0] != n:
            self.clock = np.zeros(n)
            self._t_last = float(t)
        dt = max(0.0, float(t) - float(self._t_last))
        self._t_last = float(t)
        if dt > 0:
            # per vehicle: d = |L(clock) - p|, rate = clip((K - d) / (K - gate K), 0, 1),
            # clock = min(clock + rate dt, duration) (compiled: numpy's arithmetic, one call)
            p = np.ascontiguousarray(p)
            den = max(self.K - self.gate * self.K, 1e-9)
            self.clock = _advance(self.clock, self._tau, self._pos, p, self.K, den, dt, self.L.duration)
        tgt = np.empty((n, 3))
        _interp3(self.clock, self._tau, self._pos, tgt)  # = self.at(self.clock)
        fin = self.clock >= self.L.duration
        if single:
            return tgt[0], fin[0]
        return tgt, fin


@nb.njit(cache=True)
def _advance(clock, tau, pos, p, K, den, dt, duration):
    """The schedule clocks after ``dt`` s (see :meth:`BalancePlanner.target`); NaN stays NaN."""
    at = np.empty((clock.shape[0], 3))
    _interp3(clock, tau, pos, at)
    out = np.empty_like(clock)
    for i in range(clock.shape[0]):
        e0, e1, e2 = at[i, 0] - p[i, 0], at[i, 1] - p[i, 1], at[i, 2] - p[i, 2]
        d = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)  # as np.linalg.norm
        rate = (K - d) / den
        if rate < 0.0:
            rate = 0.0
        elif rate > 1.0:
            rate = 1.0
        c = clock[i] + rate * dt
        out[i] = duration if c > duration else c
    return out


@dataclass(frozen=True)
class PlannerSettings:
    """The BalancePath K and lead a controller is flown with; None keeps :class:`BalanceConfig`'s.

    A controller declares its own (:attr:`st3m.control.interface.Controller.planner`): the PID chases
    targets on the reference (lead 0); the ST3M policy flies its training K and a lead chosen on the
    tuning trajectories (``docs/tuning.md``).
    """

    K_m: float | None = None  # m, max spacing / lead distance
    lead_s: float | None = None  # s, how far ahead in trajectory time the targets aim

    def __post_init__(self) -> None:
        if self.K_m is not None and not self.K_m > 0:
            raise St3mError(f"PlannerSettings.K_m must be > 0 m (or None), got {self.K_m!r}")
        if self.lead_s is not None and not self.lead_s >= 0:
            raise St3mError(f"PlannerSettings.lead_s must be >= 0 s (or None), got {self.lead_s!r}")


class FlownWithPlanner(Protocol):
    """Anything that declares the BalancePath settings it is flown with (every controller)."""

    planner: PlannerSettings


def config_for(
    controller: FlownWithPlanner | None = None,
    base: BalanceConfig | None = None,
    K_m: float | None = None,
    lead_s: float | None = None,
) -> BalanceConfig:
    """The BalancePath configuration a controller flies with (evaluation and ground station alike).

    ``base`` (default :class:`BalanceConfig`), with K and the lead each taken
    from the argument when given, else from the controller's
    :class:`PlannerSettings` when set, else from the base.
    """
    cfg = base or BalanceConfig()
    own = controller.planner if controller is not None else PlannerSettings()
    K = K_m if K_m is not None else own.K_m
    if K is not None:
        cfg = replace(cfg, K_m=float(K))
    lead = lead_s if lead_s is not None else own.lead_s
    if lead is not None:
        cfg = replace(cfg, lead_s=float(lead))
    return cfg


# Compile (or load from numba's cache) now, at import, not in the first control tick of a flight.
_advance(np.zeros(1), np.array([0.0, 1.0]), np.zeros((2, 3)), np.zeros((1, 3)), 1.0, 1.0, 0.01, 1.0)
