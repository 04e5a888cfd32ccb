"""Batched evaluation flights: N vehicles (one per seed) fly one trajectory at once.

The world is :func:`st3m.sim.dynamics.step_inplace` with the realistic
:class:`~st3m.sim.ptable.SimOptions` (ground contact on) at 100 Hz control /
400 Hz physics. With ``randomize`` each vehicle gets the training
distribution of :mod:`st3m.sim.randomization` - physical parameters, a
command latency of 0-30 ms, a steady wind plus an Ornstein-Uhlenbeck gust,
estimate noise and biases (the controller sees the noisy estimate, the
metrics the truth). ``transition`` (and any trajectory marked
``start_on_ground``) starts on the ground at rest with the motors stopped;
the others start in hover at the first reference point.

Each tick: the planner gives the hover targets from the (estimated)
positions, the controller the commands, the latency ring delays them, the
physics advances. :class:`FlightLog` records everything the metrics need.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from st3m.eval.controllers import Controller
from st3m.eval.crash import CRASH_IMPACT_M_S, CRASH_REASONS, crash_codes
from st3m.planning.balancepath import BalanceConfig, BalancePlanner, config_for
from st3m.planning.trajectories import Trajectory
from st3m.sim import dynamics as D
from st3m.sim.frames import euler_from_quat, rotmat
from st3m.sim.params import VehicleParams
from st3m.sim.plant import Plant
from st3m.sim.ptable import SimOptions
from st3m.sim.randomization import Randomization
from st3m.sim.trim import hover_trim

__all__ = ["FlightLog", "World", "fly", "crash_check", "CRASH_IMPACT_M_S", "DT", "N_SUB"]

DT = 0.01  # s, control period (100 Hz)
N_SUB = 4  # physics substeps (400 Hz)


@dataclass
class FlightLog:
    """Recorded flights. T samples (after each step), N vehicles."""

    controller: str
    trajectory: str
    t: np.ndarray  # (T,) s
    pos: np.ndarray  # (T, N, 3) m NED, true
    vel: np.ndarray  # (T, N, 3) m/s NED, true
    euler: np.ndarray  # (T, N, 3) rad (roll, pitch, yaw), true
    omega: np.ndarray  # (T, N, 3) rad/s, true body rates
    target: np.ndarray  # (T, N, 3) m NED, the hover targets the controller chased
    ref: np.ndarray  # (T, 3) m NED, the reference trajectory at t
    command: np.ndarray  # (T, N, 5)
    planner_done: np.ndarray  # (T, N) bool
    crash_step: np.ndarray  # (N,) first crashed sample index, -1 if none
    crash_reason: list[str] = field(default_factory=list)
    ref_duration: float = 0.0  # s, the reference's duration (the metrics window)
    ref_end: np.ndarray = field(default_factory=lambda: np.zeros(3))


class World(Plant):
    """N simulated vehicles for an evaluation flight: the shared :class:`~st3m.sim.plant.Plant`
    plus the hover trim and :meth:`place`."""

    def __init__(
        self,
        vehicle: VehicleParams,
        n: int,
        randomize: bool = False,
        seed: int = 0,
        options: SimOptions | None = None,
        randomization: Randomization | None = None,
        common_draw: bool = False,
    ) -> None:
        super().__init__(
            vehicle, n, options, randomize, randomization, np.random.default_rng(seed), DT, N_SUB
        )
        self.trim = hover_trim(vehicle, self.options)
        self.redraw()
        if randomize and common_draw:  # every vehicle gets vehicle 0's draw (the tuner compares gains fairly)
            for a in (self.ptable, self.latency, self.wind_mean, self.wind, self.rate_bias, self.vel_bias):
                a[:] = a[0]

    def place(self, position: np.ndarray, on_ground: bool) -> None:
        """At rest at ``position`` (3,): on the ground with motors off, or in hover at the trim."""
        x = D.hover_state(self.n, position)
        if on_ground:
            x[:, 2] = -self.vehicle.geometry.gear_height_m
            self.cmd_buf[:] = 0.0
        else:
            x[:, 13:16] = self.trim.omega
            x[:, 16:18] = self.trim.mu
            self.cmd_buf[:] = self.trim.command
        self.state = x


def crash_check(x: np.ndarray, gear_h: float) -> tuple[np.ndarray, np.ndarray]:
    """Simulator states (N, 18) -> (N,) crashed now, (N,) reason code (see :mod:`st3m.eval.crash`)."""
    finite = np.isfinite(x).all(axis=1)
    xs = np.where(finite[:, None], x, 0.0)
    R = rotmat(xs[:, 6:10])
    vel_ned = np.einsum("nij,nj->ni", R, xs[:, 3:6])
    codes = np.where(finite, crash_codes(xs[:, 0:3], vel_ned, R[:, 2, 2], gear_h), 1)
    return codes > 0, codes


def fly(
    controller: Controller,
    trajectory: Trajectory,
    vehicle: VehicleParams,
    n: int = 1,
    randomize: bool = False,
    seed: int = 0,
    balance: BalanceConfig | None = None,
    tail_s: float = 15.0,
    options: SimOptions | None = None,
    common_draw: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> FlightLog:
    """Fly ``controller`` through ``trajectory`` with ``n`` vehicles (seeds); returns the log.

    ``balance=None`` uses the default BalancePath, with the controller's
    ``planner_lead_s`` when it has one (the PID: 0). The flight lasts the planned path's
    duration plus ``tail_s`` (time to
    finish is detected within it). Vehicles that crash are frozen. ``progress(k, T)``, when given,
    is called every 100 steps and at the end (steps flown, steps in all).
    """
    world = World(vehicle, n, randomize, seed, options, common_draw=common_draw)
    world.place(trajectory.start, trajectory.start_on_ground)
    if balance is None:
        balance = config_for(controller)
    planner = BalancePlanner.plan(trajectory, balance)
    controller.reset(n)
    steps = int(np.ceil((planner.L.duration + tail_s) / DT))
    T = steps
    log = FlightLog(
        controller=getattr(controller, "name", type(controller).__name__),
        trajectory=trajectory.name,
        t=np.arange(1, T + 1) * DT,
        pos=np.zeros((T, n, 3)),
        vel=np.zeros((T, n, 3)),
        euler=np.zeros((T, n, 3)),
        omega=np.zeros((T, n, 3)),
        target=np.zeros((T, n, 3)),
        ref=trajectory.at(np.arange(1, T + 1) * DT),
        command=np.zeros((T, n, 5)),
        planner_done=np.zeros((T, n), dtype=bool),
        crash_step=-np.ones(n, dtype=np.int64),
        crash_reason=[""] * n,
        ref_duration=trajectory.duration,
        ref_end=trajectory.end,
    )
    gear_h = vehicle.geometry.gear_height_m
    alive = np.ones(n, dtype=bool)
    frozen = world.state.copy()
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        for k in range(T):
            est = world.estimate()
            tgt, done = planner.target(k * DT, est.pos)
            cmd = controller.command(est, tgt)
            world.step(cmd)
            x = world.state
            crashed, reason = crash_check(x, gear_h)
            new = crashed & alive
            for i in np.flatnonzero(new):
                log.crash_step[i] = k
                log.crash_reason[i] = CRASH_REASONS[int(reason[i])]
            alive &= ~crashed
            frozen[alive] = x[alive]
            x[~alive] = frozen[~alive]  # crashed vehicles stay where they crashed
            x[~alive, 3:6] = 0.0
            x[~alive, 10:13] = 0.0
            R = rotmat(x[:, 6:10])
            log.pos[k] = x[:, 0:3]
            log.vel[k] = np.einsum("nij,nj->ni", R, x[:, 3:6])
            log.euler[k] = euler_from_quat(x[:, 6:10])
            log.omega[k] = x[:, 10:13]
            log.target[k] = tgt
            log.command[k] = cmd
            log.planner_done[k] = done
            if progress is not None and (k % 100 == 99 or k == T - 1):
                progress(k + 1, T)
    return log
