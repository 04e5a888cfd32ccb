"""``st3m bench failsafe``: how gently the firmware's link-loss failsafe lands.

Each run is one sim-device (:class:`~st3m.simdevice.device.SimDevice`, the
firmware core's host build in the simulator, ticked exactly as ``st3m
sim-device`` ticks it) with the training randomisation on (airframe, wind
and gusts, ``--randomize``) and the IMU's turn-on biases and noise, seeded.
A ground station in the same process, on a :class:`LoopbackPort`, flies it
like ``st3m link`` would and then vanishes like ``kill -9``:

1. idle COMMANDs (throttle 0) for :data:`IDLE_S` while the vehicle rests on the
   ground (the AHRS aligns, the vertical-speed estimate calibrates), then ARM;
2. the PID baseline (:class:`~st3m.control.pid.DualLoopPID`, on the true state,
   as the side channel gives it) climbs at :data:`CLIMB_M_S` to the altitude,
   holds it for :data:`HOLD_S`, then, with ``cruise_m_s > 0``, flies north at
   that speed for :data:`CRUISE_S`;
3. the station stops sending (link loss): the firmware's FAILSAFE_HOLD,
   FAILSAFE_DESCEND and touchdown detector take over until it disarms.

The touchdown speed is the true vertical speed at the last physics sample
before the gear first touches the ground (CG within the gear height).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from st3m.errors import St3mError
from st3m.flight.crash import CRASH_IMPACT_M_S
from st3m.protocol import Arm, Command, Decoder, Telemetry, encode
from st3m.protocol.messages import VehicleState
from st3m.sim.params import VehicleParams
from st3m.sim.plant import FlightState
from st3m.simdevice.device import DeviceConfig, SimDevice
from st3m.simdevice.transport import LoopbackPort

__all__ = [
    "FailsafeRun",
    "fly_link_loss",
    "bench_failsafe",
    "DEFAULT_ALTITUDES_M",
    "GOAL_TOUCHDOWN_M_S",
    "IDLE_S",
    "CLIMB_M_S",
    "HOLD_S",
    "CRUISE_S",
]

DEFAULT_ALTITUDES_M = (2.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0)  # cycled over the seeds
GOAL_TOUCHDOWN_M_S = 1.5  # issue 14: touchdown vertical speed at most this
IDLE_S = 2.0  # on the ground, idle commands, before ARM
CLIMB_M_S = 3.0  # the station's climb rate to the altitude
HOLD_S = 3.0  # hover at the altitude before the link is lost (or the cruise begins)
CRUISE_S = 6.0  # cruise north before the link is lost
_TICK_US = 1000


@dataclass(frozen=True)
class FailsafeRun:
    """One link-loss flight.

    Attributes:
        seed: the device's seed (randomisation, IMU).
        altitude_m: height above the ground at link loss, m (true).
        speed_at_loss_m_s: true horizontal speed at link loss, m/s.
        touchdown_v_m_s: true vertical speed at touchdown, m/s (down +); NaN if it never touched down.
        touchdown_h_m_s: true horizontal speed at touchdown, m/s.
        upright: the vehicle ended upright (body z within 30 deg of down).
        disarmed: the firmware disarmed (touchdown detector or the descent time limit).
        disarm_after_touchdown_s: time from touchdown to DISARMED, s (NaN if not both).
        descent_s: time from link loss to touchdown, s.
        est_v_at_loss_m_s: the firmware's vertical-speed estimate minus the truth at link loss, m/s
            (NaN if the estimate was not valid).
        est_v_at_touchdown_m_s: the same just before touchdown, m/s: the drift over the descent.
    """

    seed: int
    altitude_m: float
    speed_at_loss_m_s: float
    touchdown_v_m_s: float
    touchdown_h_m_s: float
    upright: bool
    disarmed: bool
    disarm_after_touchdown_s: float
    descent_s: float
    est_v_at_loss_m_s: float
    est_v_at_touchdown_m_s: float


class _Station:
    """The ground station of the bench: idle, ARM, PID to the targets, then silence."""

    def __init__(self, vehicle: VehicleParams, altitude_m: float, cruise_m_s: float) -> None:
        from st3m.control.pid import DualLoopPID, load_gains

        self.ctrl = DualLoopPID(vehicle, load_gains()[0])
        self.ctrl.reset(1)
        self.alt = float(altitude_m)
        self.cruise = float(cruise_m_s)
        self.seq = 0
        self.climb_end_s = IDLE_S + self.alt / CLIMB_M_S
        self.loss_s = self.climb_end_s + HOLD_S + (CRUISE_S if self.cruise > 0 else 0.0)
        self.armed_sent = False

    def _send(self, port: LoopbackPort, msg: Command | Arm) -> None:
        port.send(encode(msg, self.seq & 0xFFFF))
        self.seq += 1

    def target(self, t: float) -> np.ndarray:
        up = min(self.alt, max(0.0, t - IDLE_S) * CLIMB_M_S)
        t_cruise = max(0.0, t - self.climb_end_s - HOLD_S)
        return np.array([[self.cruise * t_cruise, 0.0, -up]])

    def on_telemetry(self, port: LoopbackPort, t: float, state: FlightState, hover_tilt: float) -> None:
        if t >= self.loss_s:
            return  # kill -9: nothing more is sent
        if t < IDLE_S:
            self._send(port, Command((0.0, 0.0, 0.0), (hover_tilt, hover_tilt)))
            return
        if not self.armed_sent:
            self._send(port, Arm(1))
            self.armed_sent = True
        c = self.ctrl.command(state, self.target(t))[0]
        c = np.where(np.isfinite(c), c, 0.0)
        self._send(port, Command((float(c[0]), float(c[1]), float(c[2])), (float(c[3]), float(c[4]))))


def fly_link_loss(
    vehicle: VehicleParams,
    seed: int,
    altitude_m: float,
    cruise_m_s: float = 0.0,
    randomize: bool = True,
    open_loop: bool = False,
) -> FailsafeRun:
    """Fly one run (module docstring) and measure its touchdown.

    Args:
        vehicle: the airframe.
        seed: seeds the device (randomisation, IMU bias and noise).
        altitude_m: link loss at this height, m (0.5 .. 100).
        cruise_m_s: horizontal speed at link loss, m/s (0 = hover).
        randomize: the training randomisation of airframe and wind.
        open_loop: fly the failsafe's open-loop throttles (the vertical-speed loop off: ``vz_kp = 0``),
            as the firmware did before it had one.
    """
    if not (math.isfinite(altitude_m) and 0.5 <= altitude_m <= 100.0):
        raise St3mError(f"the link-loss altitude must be 0.5..100 m, got {altitude_m!r}")
    if not (math.isfinite(cruise_m_s) and 0.0 <= cruise_m_s <= 20.0):
        raise St3mError(f"the cruise speed must be 0..20 m/s, got {cruise_m_s!r}")
    port = LoopbackPort()
    dev = SimDevice(vehicle, DeviceConfig(speed=math.inf, seed=seed, randomize=randomize), [port])
    if open_loop:
        from st3m.firmware.core import FirmwareCore

        cfg = dev.core.config
        cfg.vz_kp = 0.0
        cfg.vz_ki = 0.0
        dev.core = FirmwareCore(cfg, 0)
    station = _Station(vehicle, altitude_m, cruise_m_s)
    hover_tilt = float(dev.core.config.hover_tilt_rad)
    dec = Decoder()
    gear = vehicle.geometry.gear_height_m
    end_s = station.loss_s + dev.core.config.hold_us * 1e-6 + dev.core.config.descend_max_us * 1e-6 + 5.0
    t_us = 0
    loss: dict[str, float] | None = None
    touch: dict[str, float] | None = None
    prev_v = np.zeros(3)
    prev_est = math.nan
    disarm_s = math.nan
    while t_us * 1e-6 < end_s:
        t_us += _TICK_US
        dev.tick(t_us)
        t = t_us * 1e-6
        for d in dec.feed(port.take()):
            if isinstance(d.message, Telemetry):
                station.on_telemetry(port, t, FlightState.from_state(dev.world.state.copy()), hover_tilt)
        p, v = dev.world.position_velocity()
        if loss is None and t >= station.loss_s:
            v_est, ok = dev.core.vertical_speed()
            loss = {"alt": -p[2] - gear, "speed": float(np.hypot(v[0], v[1])),
                    "est": v_est - v[2] if ok else math.nan, "t": t}  # fmt: skip
        if loss is not None and touch is None and -p[2] <= gear:
            touch = {
                "v": float(prev_v[2]),
                "h": float(np.hypot(prev_v[0], prev_v[1])),
                "t": t,
                "est": prev_est,
            }
        if loss is not None and dev.state == VehicleState.DISARMED:
            disarm_s = t
            break
        prev_v = v
        if loss is not None and touch is None:
            v_est, ok = dev.core.vertical_speed()
            prev_est = v_est - v[2] if ok else math.nan
    x = dev.world.state[0]
    q = x[6:10] / np.linalg.norm(x[6:10])
    r22 = 1.0 - 2.0 * (q[1] ** 2 + q[2] ** 2)
    dev.close()
    assert loss is not None
    return FailsafeRun(
        seed=seed,
        altitude_m=round(loss["alt"], 3),
        speed_at_loss_m_s=round(loss["speed"], 3),
        touchdown_v_m_s=round(touch["v"], 4) if touch else math.nan,
        touchdown_h_m_s=round(touch["h"], 4) if touch else math.nan,
        upright=bool(r22 > math.cos(math.radians(30.0))),
        disarmed=bool(math.isfinite(disarm_s)),
        disarm_after_touchdown_s=round(disarm_s - touch["t"], 3)
        if touch and math.isfinite(disarm_s)
        else math.nan,
        descent_s=round(touch["t"] - loss["t"], 3) if touch else math.nan,
        est_v_at_loss_m_s=round(loss["est"], 4),
        est_v_at_touchdown_m_s=round(touch["est"], 4) if touch else math.nan,
    )


def bench_failsafe(
    vehicle: VehicleParams,
    seeds: int = 20,
    altitudes_m: tuple[float, ...] = DEFAULT_ALTITUDES_M,
    cruise_m_s: float = 0.0,
    randomize: bool = True,
    open_loop: bool = False,
    first_seed: int = 0,
    progress: Any = None,
) -> dict[str, Any]:
    """``seeds`` runs of :func:`fly_link_loss` (seed k at ``altitudes_m[k % len]``) -> figures and runs."""
    if seeds < 1:
        raise St3mError(f"--seeds must be >= 1, got {seeds}")
    if not altitudes_m:
        raise St3mError("give at least one altitude")
    runs = []
    for k in range(seeds):
        seed = first_seed + k
        r = fly_link_loss(vehicle, seed, altitudes_m[k % len(altitudes_m)], cruise_m_s, randomize, open_loop)
        runs.append(r)
        if progress is not None:
            progress(r)
    v = np.array([r.touchdown_v_m_s for r in runs])
    landed = np.isfinite(v)
    vv = v[landed]
    return {
        "seeds": seeds,
        "first_seed": first_seed,
        "altitudes_m": list(altitudes_m),
        "cruise_m_s": cruise_m_s,
        "randomize": randomize,
        "open_loop": open_loop,
        "touchdown_mean_m_s": float(vv.mean()) if vv.size else math.nan,
        "touchdown_worst_m_s": float(vv.max()) if vv.size else math.nan,
        "touched_down": int(landed.sum()),
        "over_goal": int((vv > GOAL_TOUCHDOWN_M_S).sum()),
        "crashes": int((vv > CRASH_IMPACT_M_S).sum() + sum(not r.upright for r in runs)),
        "not_disarmed": int(sum(not r.disarmed for r in runs)),
        "estimate_error_worst_m_s": float(
            np.nanmax(np.abs([[r.est_v_at_loss_m_s, r.est_v_at_touchdown_m_s] for r in runs]))
        ),
        "goal_m_s": GOAL_TOUCHDOWN_M_S,
        "runs": [asdict(r) for r in runs],
    }
