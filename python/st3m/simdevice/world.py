"""The sim-device's world: the evaluation's physics for one vehicle, driven by firmware outputs.

The plant is :class:`st3m.flight.world.World` (a :class:`st3m.sim.plant.Plant`; N = 1, no
randomisation), as the evaluation's: the same
parameter table, the same start state (:meth:`World.place`: on the ground at
rest with the motors stopped for ``transition``) and the same integrator.
``st3m eval`` calls ``step_inplace(dt=0.01, n_sub=4)``; here the physics
advances one 2.5 ms substep at a time (``step_inplace(dt=0.0025, n_sub=1)``),
which is bit-for-bit the same integration (each RK4 substep holds the
actuator command and advances the motor and servo models once), so a command
can change at any 400 Hz substep instead of only every 10 ms.

Rates, honestly:

* physics: 400 Hz (2.5 ms RK4 substeps, motor lag and servo slew inside);
* actuators: the firmware's throttle/tilt outputs are sampled at the start of
  each substep (zero-order hold, at most 2.5 ms of extra delay);
* IMU: the firmware is fed at 1 kHz; each sample is the true specific force
  and body rates *linearly interpolated* between the two bracketing 400 Hz
  physics samples, then passed through the vehicle file's
  :class:`~st3m.sim.imu.ImuModel` (turn-on bias plus white noise per sample).

With ``randomize`` the world is drawn from the training distribution
(:mod:`st3m.sim.randomization`, seeded): mass, inertia, thrust and torque
constants and motor lag of the airframe, a steady wind and an
Ornstein-Uhlenbeck gust on top of it (advanced at every substep). The
randomisation's command latency is not used here: the link's latency is the
device's own impairment (``--latency-ms``).
"""

from __future__ import annotations

import numpy as np

from st3m.flight.world import World
from st3m.planning.trajectories import Trajectory
from st3m.sim import dynamics as D
from st3m.sim.frames import rotmat
from st3m.sim.imu import ImuModel
from st3m.sim.params import G, VehicleParams
from st3m.sim.ptable import SimOptions
from st3m.sim.randomization import Randomization

__all__ = ["SimWorld", "PHYS_DT_US"]

PHYS_DT_US = 2500  # one physics substep, us (400 Hz)
_PLANT_SEED = 0x5EED  # the randomisation's stream differs from the IMU's for the same seed


class SimWorld:
    """One simulated vehicle with a microsecond clock (u64 here; the firmware sees it mod 2**32).

    Args:
        vehicle: the airframe.
        start: (3,) start position, m NED (the trajectory's first point).
        on_ground: start on the ground at rest with the motors stopped (else in hover at the trim).
        seed: seeds the IMU bias and noise.
        imu_noise: False gives the ideal IMU (true specific force and rates).
        options: simulator model switches (default: the realistic model, as ``st3m eval``).
        randomize: draw the airframe and the wind from ``randomization`` (default: the
            training distribution), seeded by ``seed``.
    """

    def __init__(
        self,
        vehicle: VehicleParams,
        start: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 0.0),
        on_ground: bool = True,
        seed: int = 0,
        imu_noise: bool = True,
        options: SimOptions | None = None,
        randomize: bool = False,
        randomization: Randomization | None = None,
    ) -> None:
        self.vehicle = vehicle
        self.randomize = bool(randomize)
        plant_seed = seed + _PLANT_SEED if randomize else seed
        self._plant = World(vehicle, 1, randomize=self.randomize, seed=plant_seed, options=options,
                                randomization=randomization)  # fmt: skip
        self._plant.place(np.asarray(start, dtype=np.float64), on_ground)
        self.state = self._plant.state  # (1, 18), advanced in place
        self.ptable = self._plant.ptable
        self.wind = self._plant.wind
        self.sf = np.zeros((1, 3))
        self.imu = ImuModel(vehicle.imu, 1, np.random.default_rng(seed), enabled=imu_noise)
        self.t_us = 0  # physics time of self.state
        # the previous physics sample, for interpolating the IMU
        self._t_prev = 0
        self._sf_prev = self._rest_specific_force()
        self.sf[:] = self._sf_prev
        self._w_prev = self.state[0, 10:13].copy()
        self._cmd = np.zeros((1, 5))

    @classmethod
    def for_trajectory(cls, vehicle: VehicleParams, trajectory: Trajectory, **kw) -> SimWorld:
        return cls(vehicle, trajectory.start, trajectory.start_on_ground, **kw)

    def _rest_specific_force(self) -> np.ndarray:
        # what the accelerometer reads before the first step: -g along body z, rotated
        R = rotmat(self.state[:, 6:10])[0]
        return (R.T @ np.array([0.0, 0.0, -G]))[None, :]

    def advance(self, t_us: int, command: tuple[float, ...] | np.ndarray) -> None:
        """Step the physics until it reaches or passes ``t_us``; each new substep holds ``command`` (5,)."""
        while self.t_us < t_us:
            self._t_prev = self.t_us
            self._sf_prev = self.sf.copy()
            self._w_prev = self.state[0, 10:13].copy()
            self._cmd[0, :] = command
            if self.randomize:
                self._gust()
            D.step_inplace(self.state, self._cmd, self.ptable, PHYS_DT_US * 1e-6, 1, self.wind, self.sf)
            self.t_us += PHYS_DT_US

    def _gust(self) -> None:
        """Advance the Ornstein-Uhlenbeck gust one substep (the same process as the training plant's)."""
        p = self._plant
        r = p.rnd
        a_g = np.exp(-PHYS_DT_US * 1e-6 / r.gust_tau_s)
        noise = p.rng.normal(size=(1, 3)) * r.gust_sigma_m_s * np.sqrt(1.0 - a_g * a_g)
        self.wind[:] = p.wind_mean + a_g * (self.wind - p.wind_mean) + noise

    def imu_sample(self, t_us: int) -> tuple[np.ndarray, np.ndarray]:
        """Measured (accel (3,), gyro (3,)) at ``t_us`` in [previous substep, current substep]."""
        span = self.t_us - self._t_prev
        a = 1.0 if span <= 0 else min(max((t_us - self._t_prev) / span, 0.0), 1.0)
        sf = self._sf_prev + a * (self.sf - self._sf_prev)
        w = self._w_prev + a * (self.state[0, 10:13] - self._w_prev)
        acc, gyr = self.imu.sample(sf, w[None, :])
        return acc[0], gyr[0]

    def position_velocity(self) -> tuple[np.ndarray, np.ndarray]:
        """True (position (3,), velocity (3,)) in NED, m and m/s, at ``self.t_us``."""
        x = self.state[0]
        R = rotmat(x[None, 6:10])[0]
        return x[0:3].copy(), R @ x[3:6]

    def truth(self) -> dict[str, list[float]]:
        """The true state as plain lists (for the device's truth log)."""
        x = self.state[0]
        p, v = self.position_velocity()
        return {
            "pos": p.tolist(),
            "vel": v.tolist(),
            "quat": x[6:10].tolist(),
            "omega": x[10:13].tolist(),
            "rotor": x[13:16].tolist(),
            "mu": x[16:18].tolist(),
        }
