"""The evaluation's world: N simulated vehicles placed at a trajectory's start, at 100 Hz / 400 Hz.

One :class:`~st3m.sim.plant.Plant` (the training task's physics,
randomisation and estimate) plus the hover trim and :meth:`World.place`, so
the evaluation flights (:func:`st3m.eval.sim.fly`), the PID tuner and the
sim-device (:class:`st3m.simdevice.world.SimWorld`) start a vehicle the same
way: on the ground at rest with the motors stopped, or in hover at the trim.
"""

from __future__ import annotations

import numpy as np

from st3m.sim import dynamics as D
from st3m.sim.params import VehicleParams
from st3m.sim.plant import Plant
from st3m.sim.ptable import SimOptions
from st3m.sim.randomization import Randomization
from st3m.sim.trim import hover_trim

__all__ = ["World", "DT", "N_SUB"]

DT = 0.01  # s, control period (100 Hz)
N_SUB = 4  # physics substeps (400 Hz)


class World(Plant):
    """N simulated vehicles for an evaluation flight: the shared :class:`~st3m.sim.plant.Plant`
    plus the hover trim and :meth:`place`.

    Args:
        vehicle: the airframe.
        n: vehicles flown at once.
        randomize: draw the training distribution per vehicle (see :mod:`st3m.sim.plant`).
        seed: seeds the draws and the estimate noise.
        options: simulator model switches (default: the realistic model).
        randomization: the distribution (default: training's).
        common_draw: every vehicle gets vehicle 0's draw (the PID tuner compares gains fairly).
    """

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
        if randomize and common_draw:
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
