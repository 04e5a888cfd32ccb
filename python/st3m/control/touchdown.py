"""The end of every landing: the land detector with its altitude hint and its throttle probe.

The ground station (both modes) and the evaluation fly a landing the same
way: the reference sinks gently below the *estimated* ground (it cannot know
the true one to better than the position source's vertical error, a metre
on a GPS) and :class:`Touchdown` says when the vehicle rests on its gear.
The decision is the C core's ``st3m_land`` (:mod:`st3m.firmware.land`: an
impact, stillness, then a throttle probe); this module adds what the caller
knows and the detector must not:

* the **hint**, altitude as weak evidence only: a probe may begin only once
  the flight has been up (the target above ``flown_m``), while the target
  is below ``hint_height_m`` and not climbing, and either the estimate is
  below ``hint_height_m`` too or the target has sunk below the estimated
  ground. Whenever the vehicle is not low (the climb test aside) the
  detector is re-armed, so an impact high up (a gust) is forgotten. A probe without an impact (a touchdown too
  soft to register) waits until the target has sunk below the estimated
  ground, so a steady final descent is not probed on the way down;
* the **probe**: while the verdict is PROBING each rotor's throttle is
  ``probe_frac`` of its hover trim, or the controller's own throttle where
  that is lower (so the probe never adds thrust and the airframe stays
  balanced). In the air the vehicle then accelerates down at about
  ``(1 - probe_frac) g``, which the detector sees within tens of milliseconds
  *of the probe acting*, and the controller's command returns;
* the **link**: the ground station's probe acts only when a COMMAND carrying
  it reaches the vehicle, a round trip after it begins (hundreds of
  milliseconds through a radio), and can be lost in a burst. Until then the
  IMU reads a hover, which looks as still as the gear. So LANDED is accepted
  only after the vehicle has acknowledged the probe and flown it for
  ``confirm_s`` without a fall (``probe_acked``: its TELEMETRY acknowledges a
  probe COMMAND and it is ARMED, not in a failsafe). Until then the verdict
  stays PROBING, and the detector keeps watching for the fall.

LANDED is final for the caller: idle the motors and disarm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from st3m.errors import St3mError
from st3m.firmware.land import LandDetector, LandDetectorConfig, LandVerdict

__all__ = ["TouchdownConfig", "Touchdown", "LandVerdict", "own_landing"]


@dataclass(frozen=True)
class TouchdownConfig:
    """The hint and the probe around the C detector (units in the names)."""

    hint_height_m: float = 5.0  # above the gear: the estimate (or target) below this may be on the ground
    flown_m: float = 1.0  # the target must have been this high (above the gear) before any probe
    climb_m_s: float = 0.05  # a target rising faster than this is taking off: no probe
    probe_frac: float = 0.5  # probe throttle, fraction of the hover throttle
    confirm_s: float = (
        0.3  # the probe acknowledged and flown this long before LANDED (a fall shows in < 0.1 s)
    )
    detector: LandDetectorConfig = field(default_factory=LandDetectorConfig)

    def __post_init__(self) -> None:
        for name in ("hint_height_m", "flown_m", "climb_m_s", "confirm_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise St3mError(f"touchdown: {name} must be a finite number > 0, got {v!r}")
        if not (math.isfinite(self.probe_frac) and 0 <= self.probe_frac < 1):
            raise St3mError(f"touchdown: probe_frac must be in [0, 1), got {self.probe_frac!r}")


class Touchdown:
    """One vehicle's land detector, hint and probe (module docstring).

    ``hover_throttle`` is the trim's, one per rotor (fractions), ``gear_height_m`` the CG's
    height above the gear contact (m); heights are measured above resting on
    the gear, NED positions in m.
    """

    def __init__(self, hover_throttle, gear_height_m: float, config: TouchdownConfig | None = None) -> None:
        hover = np.asarray(hover_throttle, dtype=np.float64).reshape(-1)
        if hover.size == 0 or not (np.isfinite(hover).all() and (hover > 0).all() and (hover < 1).all()):
            raise St3mError(f"touchdown: hover_throttle must be fractions in (0, 1), got {hover_throttle!r}")
        if not (math.isfinite(gear_height_m) and gear_height_m >= 0):
            raise St3mError(f"touchdown: gear_height_m must be a finite number >= 0, got {gear_height_m!r}")
        self.cfg = config or TouchdownConfig()
        self.gear = float(gear_height_m)
        self.probe_throttle = tuple(float(x) for x in self.cfg.probe_frac * hover)
        self.det = LandDetector(self.cfg.detector)
        self.flown = False
        self.near = False  # low, after the flight has been up: impacts are kept
        self._prev: tuple[int, float] | None = None  # (t_us, target height)
        self.verdict = LandVerdict.AIRBORNE
        self.landed_t_us: int | None = None
        self.first_probe_t_us: int | None = None
        self.acted_t_us: int | None = None  # when the vehicle first acknowledged flying this probe
        self.bad_samples = 0

    def rearm(self) -> None:
        """Forget any impact, stillness and probe (a landing that begins in the air starts afresh)."""
        self.det.rearm()
        self.acted_t_us = None
        if self.verdict is not LandVerdict.LANDED:
            self.verdict = LandVerdict.AIRBORNE

    def hint(self, t_us: int, est_pos: np.ndarray, target: np.ndarray) -> bool:
        """The weak altitude evidence at ``t_us`` (module docstring); also tracks ``flown``."""
        h_est = -float(est_pos[2]) - self.gear
        h_tgt = -float(target[2]) - self.gear
        if h_tgt > self.cfg.flown_m:
            self.flown = True
        rising = False
        if self._prev is not None:
            dt = ((int(t_us) - self._prev[0]) % 2**32) * 1e-6
            rising = dt > 0 and (h_tgt - self._prev[1]) / dt > self.cfg.climb_m_s
        self._prev = (int(t_us), h_tgt)
        if not (math.isfinite(h_est) and math.isfinite(h_tgt)):
            self.near = False
            return False
        low = h_est < self.cfg.hint_height_m or h_tgt < 0.0
        self.near = self.flown and h_tgt < self.cfg.hint_height_m and low  # impacts count from here
        return self.near and not rising

    def update(
        self,
        t_us: int,
        accel,
        gyro,
        est_pos: np.ndarray,
        target: np.ndarray,
        landing: bool = True,
        probe_acked: bool = True,
    ) -> LandVerdict:
        """Feed one IMU sample (body axes) and judge at ``t_us``; LANDED stays LANDED.

        ``landing=False`` (the plan still flying): the impact is kept (with the hint) but no probe
        begins, so a plan that meets the ground runs to its end and its landing then probes at once.
        ``probe_acked``: this sample was taken while the vehicle flew the probe (module docstring);
        True where the probe acts at once (the evaluation). While it is False the probe's
        confirmation time starts again.
        """
        if self.verdict is LandVerdict.LANDED:
            return self.verdict
        if not self.det.feed(accel, gyro, t_us):
            self.bad_samples += 1
        hint = self.hint(t_us, est_pos, target)
        info = self.det.info()
        if not self.near and not info["probing"]:
            self.det.rearm()
        below = -float(target[2]) - self.gear < 0.0  # the target has sunk below the estimated ground
        v = self.det.step(t_us, landing and hint and (info["impact_seen"] or info["probing"] or below))
        if v is LandVerdict.AIRBORNE or not probe_acked:
            self.acted_t_us = None
        elif self.acted_t_us is None:
            self.acted_t_us = int(t_us)
        if v is LandVerdict.PROBING and self.first_probe_t_us is None:
            self.first_probe_t_us = int(t_us)
        if v is LandVerdict.LANDED:
            acted = self.acted_t_us
            if acted is None or (int(t_us) - acted) % 2**32 < self.cfg.confirm_s * 1e6:
                v = LandVerdict.PROBING  # the probe has not acted long enough: a hover looks as still
            else:
                self.landed_t_us = int(t_us)
        self.verdict = v
        return v

    def probe(self, throttle=None) -> tuple[float, ...]:
        """The throttles to command while PROBING: each rotor at ``probe_frac`` of its hover trim, or at
        the controller's ``throttle`` (one per rotor) where that is lower: the probe never adds thrust."""
        if throttle is None:
            return self.probe_throttle
        return tuple(min(p, float(c)) for p, c in zip(self.probe_throttle, throttle, strict=True))

    def info(self) -> dict[str, int | bool]:
        """The detector's counters (:meth:`st3m.firmware.land.LandDetector.info`)."""
        return self.det.info()


def own_landing(controller) -> None:
    """Hand the landed decision to :class:`Touchdown`: the controller's own altitude-only land test is off.

    The PID and the ST3M controller idle their motors (the PID) or clear their
    integrators when the *estimate* rests at a ground target
    (:mod:`st3m.control.land`). On a GPS-class source the estimate is a metre
    off: the PID would stop its rotors a metre up. Where :class:`Touchdown`
    decides (the ground station, the evaluation's landing), the caller turns
    that test off; the motors stop when the vehicle disarms.
    """
    if hasattr(controller, "land_height_m"):
        controller.land_height_m = -math.inf
