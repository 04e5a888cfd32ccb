"""Domain randomisation: off by default, on by one switch (``randomize=True``).

Each episode draws, per vehicle: mass, inertia, K_F, K_M and motor lag
multipliers; IMU/estimate noise levels and turn-on biases; a command latency
of 0-30 ms (the Bluetooth link, in whole 10 ms control steps); a steady wind
and an Ornstein-Uhlenbeck gust process on top of it.
"""

from __future__ import annotations

from dataclasses import dataclass

from st3m.sim import ptable as T

__all__ = ["Randomization", "PHYSICS_COLUMNS", "PHYSICS_FRACTIONS"]


@dataclass(frozen=True)
class Randomization:
    mass_frac: float = 0.10  # +-10 % mass
    inertia_frac: float = 0.15  # +-15 % each principal moment
    k_f_frac: float = 0.10  # +-10 % thrust constant
    k_m_frac: float = 0.20  # +-20 % torque constant
    motor_tau_frac: float = 0.30  # +-30 % motor time constant
    max_latency_steps: int = 3  # 0..30 ms at 100 Hz
    wind_max_m_s: float = 3.0  # steady wind, uniform in a disc, m/s
    gust_sigma_m_s: float = 1.0  # stationary std of the gust process, m/s
    gust_tau_s: float = 2.0  # gust correlation time, s
    # estimate noise (what the policy sees), per step, 1 sigma
    attitude_noise_rad: float = 0.01
    velocity_noise_m_s: float = 0.05
    rate_noise_rad_s: float = 0.01
    position_noise_m: float = 0.02
    rate_bias_rad_s: float = 0.01
    velocity_bias_m_s: float = 0.05


# The physical parameters each episode redraws, as 1 + U(-f, f) times the nominal, in the order the
# draws are taken (:meth:`st3m.sim.plant.Plant.redraw`): the table column, and the Randomization field
# holding its f.
PHYSICS_COLUMNS = (T.C_MASS, T.C_IXX, T.C_IYY, T.C_IZZ, T.C_K_F, T.C_K_M, T.C_TAU_MOTOR)
PHYSICS_FRACTIONS = ("mass_frac", "inertia_frac", "inertia_frac", "inertia_frac", "k_f_frac", "k_m_frac",
                     "motor_tau_frac")  # fmt: skip
