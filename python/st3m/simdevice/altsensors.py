"""The sim-device's optional height sensors: the simulator's baro and range-finder models fed to the core.

:class:`SimAltSensors` reads the world's truth at each sensor's rate
(:class:`~st3m.sim.altsensors.BaroParams` 25 Hz, BMP388 class;
:class:`~st3m.sim.altsensors.RangefinderParams` 30 Hz, VL53L1X class) through
:class:`~st3m.sim.altsensors.BaroModel` / :class:`~st3m.sim.altsensors.RangefinderModel`
and hands each reading to the firmware core as the Teensy glue does
(``FirmwareCore.baro_sample`` / ``range_sample``, with the valid flag a real
sensor gives: the range finder's is False out of range or tilted). The core
fuses them on board and sends ALT_SENSORS (``protocol/SPEC.md``). The
rotors blow (the baro's ground effect, off by default) while the mean
throttle is above 0.1. Seeded apart from the IMU and the source.
"""

from __future__ import annotations

import numpy as np

from st3m.sim.altsensors import BaroModel, BaroParams, RangefinderModel, RangefinderParams

__all__ = ["SimAltSensors"]

_SEED_OFFSET = 0xA170  # the sensors' stream differs from the IMU's and the source's for the same seed


class SimAltSensors:
    """Baro and / or range finder on the sim-device (``baro`` / ``rangefinder``: fitted or not)."""

    def __init__(
        self,
        baro: bool,
        rangefinder: bool,
        seed: int,
        baro_params: BaroParams | None = None,
        range_params: RangefinderParams | None = None,
    ) -> None:
        rng = np.random.default_rng(seed + _SEED_OFFSET)
        self.bp = baro_params or BaroParams()
        self.rp = range_params or RangefinderParams()
        self.baro = BaroModel(self.bp, 1, rng) if baro else None
        self.range = RangefinderModel(self.rp, 1, rng) if rangefinder else None
        self._baro_period_us = int(round(1e6 / self.bp.rate_hz))
        self._range_period_us = int(round(1e6 / self.rp.rate_hz))
        self._baro_next = 0
        self._range_next = 0
        self.n_baro = 0
        self.n_range = 0

    @property
    def fitted(self) -> tuple[bool, bool]:
        return self.baro is not None, self.range is not None

    def step(self, t_us: int, pos_d_m: float, quat, throttle_mean: float, core) -> None:
        """Readings due at ``t_us`` (truth: NED down m, body->NED quaternion) to ``core``."""
        if self.baro is not None and t_us >= self._baro_next:
            self._baro_next = t_us + self._baro_period_us
            z = self.baro.read(t_us * 1e-6, np.array([pos_d_m]), throttle_mean > 0.1)[0]
            core.baro_sample(float(z), True, t_us)
            self.n_baro += 1
        if self.range is not None and t_us >= self._range_next:
            self._range_next = t_us + self._range_period_us
            w, x, y, _ = quat
            c = 1.0 - 2.0 * (x * x + y * y)
            r, ok = self.range.read(np.array([pos_d_m]), np.array([c]))
            core.range_sample(float(r[0]) if ok[0] else 0.0, bool(ok[0]), t_us)
            self.n_range += 1
