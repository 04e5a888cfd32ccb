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
physics advances. :class:`~st3m.flight.log.FlightLog` records everything the metrics need; the world is
:class:`st3m.flight.world.World`. With ``landing`` each flight ends as the
ground station's do (:mod:`st3m.eval.landing`: past the plan's end the
landing reference, sinking on below the estimated ground until the land
detector says LANDED, then the motors stop); ``FlightLog.landed_step`` says
when.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from st3m.control.interface import Controller
from st3m.flight.crash import CRASH_REASONS, crash_check
from st3m.flight.log import FlightLog
from st3m.flight.world import DT, World
from st3m.planning.balancepath import BalanceConfig, BalancePlanner, config_for
from st3m.planning.trajectories import Trajectory
from st3m.sim.frames import euler_from_quat, rotmat
from st3m.sim.params import VehicleParams
from st3m.sim.ptable import SimOptions
from st3m.sim.randomization import Randomization

__all__ = ["fly"]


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
    randomization: Randomization | None = None,
    landing: bool = False,
) -> FlightLog:
    """Fly ``controller`` through ``trajectory`` with ``n`` vehicles (seeds); returns the log.

    ``balance=None`` uses the BalancePath the controller declares
    (:attr:`~st3m.control.interface.Controller.planner`; the PID: lead 0). The flight lasts the
    planned path's duration plus ``tail_s`` (time to finish is detected within it). Vehicles that
    crash are frozen. ``progress(k, T)``, when given, is called every 100 steps
    and at the end (steps flown, steps in all). ``randomization`` replaces the default
    :class:`~st3m.sim.randomization.Randomization` (e.g. stronger gusts) when randomising.
    """
    world = World(vehicle, n, randomize, seed, options, randomization, common_draw=common_draw)
    world.place(trajectory.start, trajectory.start_on_ground)
    if balance is None:
        balance = config_for(controller)
    planner = BalancePlanner.plan(trajectory, balance)
    controller.reset(n)
    land = None
    if landing:  # the ground station's landing after the plan
        from st3m.control.touchdown import own_landing
        from st3m.eval.landing import EvalLanding

        land = EvalLanding(trajectory.end, world.trim.command, vehicle.geometry.gear_height_m, n, DT)
        own_landing(controller)
    steps = int(np.ceil((planner.L.duration + tail_s) / DT))
    if land is not None:
        steps += int(np.ceil(land.ref.duration / DT))
    T = steps
    log = FlightLog(
        controller=controller.name,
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
            if land is not None:
                tgt = land.target(k * DT, tgt, done)
            cmd = controller.command(est, tgt)
            if land is not None:  # the accelerometer and gyro of the last physics step
                cmd = land.command(k, cmd, world.sf, world.state[:, 10:13], est.pos, tgt)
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
    if land is not None:
        log.landed_step = land.landed_step
    return log
