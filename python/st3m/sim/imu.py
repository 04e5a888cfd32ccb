"""IMU model: what an accelerometer and a gyroscope on the airframe read.

Accelerometer: the specific force, every force but gravity over mass, in the
body frame (at rest on the ground it reads
(0, 0, -g) in FRD), plus a turn-on bias and white noise. Gyroscope: the body
rates plus bias and white noise. Noise levels come from the vehicle file's
``[imu]`` section; biases are drawn once per vehicle (per episode).
"""

from __future__ import annotations

import numpy as np

from st3m.sim.params import Imu

__all__ = ["ImuModel"]


class ImuModel:
    """Batched over N vehicles; ``enabled=False`` gives the ideal sensor."""

    def __init__(self, imu: Imu, n: int, rng: np.random.Generator, enabled: bool = True) -> None:
        self.imu = imu
        self.n = n
        self.rng = rng
        self.enabled = enabled
        self.accel_bias = np.zeros((n, 3))
        self.gyro_bias = np.zeros((n, 3))
        self.redraw_bias()

    def redraw_bias(self) -> None:
        if self.enabled:
            self.accel_bias = self.rng.normal(size=(self.n, 3)) * self.imu.accel_bias_m_s2
            self.gyro_bias = self.rng.normal(size=(self.n, 3)) * self.imu.gyro_bias_rad_s

    def sample(self, specific_force: np.ndarray, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) true specific force (m/s^2) and body rates (rad/s) -> measured (accel, gyro)."""
        if not self.enabled:
            return specific_force.copy(), omega.copy()
        a = specific_force + self.accel_bias + self.rng.normal(size=(self.n, 3)) * self.imu.accel_noise_m_s2
        g = omega + self.gyro_bias + self.rng.normal(size=(self.n, 3)) * self.imu.gyro_noise_rad_s
        return a, g
