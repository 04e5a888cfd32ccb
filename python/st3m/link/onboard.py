"""On-board mode of the ground station: NAV_UPLINKs instead of COMMANDs (``protocol/SPEC.md`` section 10).

In on-board mode the exported policy flies on the vehicle, at 100 Hz, on the
vehicle's own state estimate (``firmware/lib/st3m_core/src/st3m_onboard.h``);
the ground station sends what that estimate and the policy need and the IMU
cannot give: the position source's position and velocity with their
vehicle-clock measurement time, and the reference. Its stabilising loop no
longer runs through the radio, so the round trip delays only the reference
and the position fixes (which the vehicle fuses at their true time).

:class:`OnboardSupervisor` is the :class:`~st3m.link.supervisor.Supervisor`
with one difference: every COMMAND it would send becomes a NAV_UPLINK built
from the same TELEMETRY frame's fresh position sample (no fresh sample: in
flight, the last sample uplinked; before the flight, the COMMAND is sent,
which also returns the vehicle to ground mode), and a corrupted frame is
answered with the last uplink again, never with a COMMAND. Everything
else is the supervisor's: the pre-arm checks, arming, the phases, landing on
Ctrl-C (the landing trajectory becomes the uplinked reference), DISARM, the
crash judgement. The ST3M controller still runs on the ground each tick: its
wrappers keep their state (the target integrator's bias, the heading frame)
and give the reference:

* ``ref_pos``: the BalancePath target plus the target integrator's bias (the
  integrator is slow, so the ground's delayed view of the vehicle is enough);
* ``ref_vel``, ``ref_acc``: the raw target's motion, differenced over the
  vehicle clock (the preview the vehicle extrapolates with, and the velocity
  the on-board target damping compares with the vehicle's own velocity);
* ``ref_yaw``: the heading frame (:mod:`st3m.control.heading`).

The COMMAND the ground controller computes is discarded (the tick records
still show it). The dual-loop PID has an on-board version too (``st3m_pid``,
the C port of :class:`~st3m.control.pid.DualLoopPID`): it flies the same
reference (its raw target, ``ref_yaw`` 0: it holds yaw north, no bias).

The track controller (:class:`~st3m.control.track.TrackController`) flies on
board too (``firmware/lib/st3m_core/src/st3m_onboard_track.h``): its whole
controller, the exported policy plus observation v2 with its memory, runs on
the vehicle, so the ground only uplinks the reference it is given each tick
(``ref_pos``: the BalancePath target, lead 0; ``ref_vel``: that target's
motion, differenced as above; ``ref_acc``: the ground controller's own
memory's low-passed acceleration, observation v2's ``a_ref``, not the raw
difference of differences: BalancePath's targets are piecewise linear, so the
raw one is a train of spikes at the corners that the vehicle's quadratic
extrapolation turns into reference jumps, up to 0.84 m over 300 ms on the
transition against 0.08 m with the filtered one; ``ref_yaw``: 0, unused on
board: the vehicle's builder turns its own yaw frame).

What flies on board is the vehicle's ``onboard_controller`` parameter
(``st3m sim-device --onboard-controller``, or the firmware's
``ST3M_FW_DEFAULT_ONBOARD_CONTROLLER`` build flag), not the ground's
``--controller``: no wire field says which controller the vehicle carries
(``protocol/SPEC.md`` section 10 is unchanged), so the ground station cannot
see a mismatch and the two must be set alike (``firmware/README.md``,
"On-board mode"). A vehicle that cannot fly its parameter's controller on
board refuses every uplink, and that the ground station does see and reports.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from st3m.control.interface import Controller
from st3m.control.pid import DualLoopPID
from st3m.control.st3m_controller import ST3MController
from st3m.control.track import TrackController
from st3m.errors import St3mError
from st3m.link.estimator import Estimate, estimate, u32_diff_us
from st3m.link.phases import Output, Phase
from st3m.link.position import PositionSample
from st3m.link.supervisor import Supervisor
from st3m.protocol.codec import ErrorKind
from st3m.protocol.messages import TELEMETRY_FLAG_CMD_REJECTED, Command, Message, NavUplink, Telemetry

__all__ = [
    "LINK_MODES",
    "ONBOARD_TYPES",
    "OnboardConfig",
    "OnboardSupervisor",
    "check_mode",
    "default_mode",
    "uplink_sigmas",
]

LINK_MODES = ("onboard", "ground")
ONBOARD_TYPES: tuple[type, ...] = (ST3MController, DualLoopPID, TrackController)
"""The controllers with an on-board version in the firmware core (the ST3M and track policies, the PID)."""
_COMMANDING = (Phase.FLY, Phase.HOLD, Phase.LAND)
_REFUSED_FRAMES = 10  # pre-flight frames with every uplink refused: the vehicle cannot fly on board
_ACC_MAX = 20.0  # m/s^2, the preview's acceleration is clipped to this (a BalancePath target never nears it)


@dataclass(frozen=True)
class OnboardConfig:
    """What the uplink says of a position source's accuracy when the source reports none (1-sigma per axis).

    A sample that reports its accuracy is uplinked with it (:func:`uplink_sigmas`);
    these are for one that does not (the sim-device's side channel sending the truth).
    """

    pos_sigma_m: float = 0.02  # the sim-device's side channel is the truth: mocap-like
    vel_sigma_m_s: float = 0.05

    def __post_init__(self) -> None:
        for name in ("pos_sigma_m", "vel_sigma_m_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0 < v <= 100):
                raise St3mError(f"OnboardConfig.{name} must be in (0, 100], got {v!r}")


def uplink_sigmas(s: PositionSample, fallback: OnboardConfig) -> tuple[float, float]:
    """(pos_sigma m, vel_sigma m/s) for a NAV_UPLINK of sample ``s``: what the source reports.

    NAV_UPLINK carries one position sigma for all three axes (SPEC.md section
    10): the larger of the reported horizontal and vertical, so no axis is
    fused as better than its source says (a GPS's 0.8 m vertical makes its
    0.5 m horizontal count as 0.8 m: conservative). A field the source does not
    report is taken from ``fallback``. Both are clamped to what the vehicle takes,
    [``SIGMA_MIN``, ``SIGMA_MAX``] (``st3m_onboard_uplink_valid`` refuses the whole
    frame, reference included, outside (0, 100]): a source that reports 150 m
    after losing its fix still gets the reference through, its position worth
    almost nothing to the filter.
    """
    if s.sigma_h_m is None and s.sigma_v_m is None:
        pos = fallback.pos_sigma_m
    else:
        pos = max(x for x in (s.sigma_h_m, s.sigma_v_m) if x is not None)
    vel = fallback.vel_sigma_m_s if s.sigma_vel_m_s is None else s.sigma_vel_m_s
    return _clamp_sigma(pos), _clamp_sigma(vel)


SIGMA_MIN = 1e-4
"""The smallest sigma uplinked, m or m/s (a tinier one would round to 0 in float32 and be refused)."""
SIGMA_MAX = 100.0
"""The largest sigma the vehicle accepts in a NAV_UPLINK, m or m/s (``st3m_onboard.h``)."""


def _clamp_sigma(v: float) -> float:
    return float(min(max(float(v), SIGMA_MIN), SIGMA_MAX))


def default_mode(controller: Controller) -> str:
    """``--mode auto``: ``onboard`` for ST3M, else ``ground``.

    The PID and the track controller fly on board only with ``--mode onboard`` given: the vehicle's
    parameter decides what flies there and a default vehicle carries ST3M, so ``auto`` never puts
    another controller's name (and its reference, its latency table) on a flight the ST3M policy
    would fly.
    """
    return "onboard" if isinstance(controller, ST3MController) else "ground"


def check_mode(mode: str, controller: Controller) -> str:
    """The mode, refused with a one-line fix when unknown or when the controller cannot fly it."""
    if mode not in LINK_MODES:
        raise St3mError(f"--mode must be one of {', '.join(LINK_MODES)}, got {mode!r}")
    if mode == "onboard" and not isinstance(controller, ONBOARD_TYPES):
        name = getattr(controller, "name", type(controller).__name__)
        raise St3mError(
            f"the {name} controller has no on-board version (the ST3M and track policies and the PID "
            "run on the vehicle; firmware/README.md, 'On-board mode'): use --mode ground"
        )
    return mode


class OnboardSupervisor(Supervisor):
    """The supervisor sending NAV_UPLINKs where it would send COMMANDs (see the module docstring)."""

    def __init__(self, *args, onboard: OnboardConfig | None = None, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        check_mode("onboard", self.controller)
        self.onboard = onboard or OnboardConfig()
        self._tel: Telemetry | None = None
        self._sample: PositionSample | None = None
        self._prev: tuple[int, np.ndarray, np.ndarray] | None = None  # (t_us, raw target, its velocity)
        self._refused = 0
        self._last_uplink: NavUplink | None = None  # resent for a corrupted frame (on_bad_frame)
        self._last_sample: PositionSample | None = None  # the newest sample uplinked
        self.counters.update(uplinks_sent=0, uplink_fallback_commands=0, uplinks_repeated=0)

    def mode_name(self) -> str:
        """On board: the latency tables' ``onboard`` entry holds for it."""
        return "onboard"

    # ------------------------------------------------------------------ inputs
    def on_telemetry(self, seq: int, tel: Telemetry, sample: PositionSample | None, sample_age_s: float):
        self._tel = tel
        self._sample = self._fresh(tel, sample, sample_age_s)
        self._sample_age_s = sample_age_s
        out = super().on_telemetry(seq, tel, sample, sample_age_s)
        self._refusal_check(tel, out)
        return out

    def _refusal_check(self, tel: Telemetry, out) -> None:
        """Before arming, a vehicle that refuses every uplink cannot fly on board: say so and stop."""
        if self.phase not in (Phase.WAIT, Phase.CONFIRM, Phase.ARM) or self.counters["uplinks_sent"] == 0:
            return
        self._refused = self._refused + 1 if tel.flags & TELEMETRY_FLAG_CMD_REJECTED else 0
        if self._refused >= _REFUSED_FRAMES:
            self._to(Phase.DONE)
            out.done = "error"
            out.error = (
                "the vehicle refuses NAV_UPLINK frames: its firmware cannot fly the on-board mode "
                "with its onboard_controller (ST3M needs a build with ST3M_WITH_POLICY; set it to pid "
                "for the PID: firmware/README.md, 'On-board mode') or rejects the values; "
                "use --mode ground"
            )

    def on_bad_frame(self, kind: ErrorKind) -> Output:
        """A corrupted frame: in flight the last NAV_UPLINK is sent again, never a COMMAND.

        The ground supervisor repeats its last COMMAND here; on board that
        COMMAND would switch the vehicle back to ground mode and fly a stale
        output. A second copy of the last uplink is harmless (the vehicle fuses
        a sample once per measurement time) and doubles that uplink's chance
        through a lossy radio. While the land detector probes, the probe's
        COMMAND goes again instead: an uplink would put the vehicle back on its
        own thrust in mid-probe, and the hover it flies would look like the gear.
        """
        out = Output()
        self.counters["rx_crc_errors" if kind is ErrorKind.CRC else "rx_framing_errors"] += 1
        up = self._probe_or_uplink()
        if self.phase in _COMMANDING and up is not None and self.resends < self.cfg.max_resends:
            self.resends += 1
            self.counters["resends"] += 1
            out.frames.append(self.frame(up, "resend"))
        return out

    def _estimate(self, tel: Telemetry, sample: PositionSample | None, age_s: float) -> Estimate | None:
        """The vehicle's own attitude (TELEMETRY) with the fresh position sample, None without one.

        On board the ground's estimate flies nothing: it feeds the crash
        judgement, the finish and landing decisions and the ground controller's
        wrappers (the reference). Each TELEMETRY frame carries the attitude the
        vehicle flies on, so the judgement is on fresh data; the ground's own
        filter (``aided``) predicts across every lost TELEMETRY frame on a held
        IMU sample and, through a lossy radio at cruise speed, can drift until
        it gates out every position sample.
        """
        fresh = self._fresh(tel, sample, age_s)
        return estimate(tel, fresh) if fresh is not None else None

    def _control(self, seq: int, tel: Telemetry, sample, age_s: float):
        """The supervisor's tick; in flight with no estimate on the ground (nothing sent), the last
        uplink again: the vehicle flies on its own estimate, and silence would starve its link."""
        n = len(self._out.frames)
        r = super()._control(seq, tel, sample, age_s)
        up = self._probe_or_uplink()
        if r is None and self.phase in _COMMANDING and len(self._out.frames) == n and up is not None:
            self.counters["uplinks_repeated"] += 1
            self._out.frames.append(self.frame(up, "repeat"))
        return r

    def _probe_or_uplink(self) -> Message | None:
        """What to send again: the land detector's probe COMMAND while it probes, else the last uplink."""
        if self.probing and self.last_cmd is not None:
            return self.last_cmd
        return self._last_uplink

    # ------------------------------------------------------------------ sending
    def _send(self, msg: Message, why: str | None = None) -> int:
        # the land detector's throttle probe goes as a COMMAND (ground mode for its 0.3 s): only
        # the ground sets its throttles; the uplinks that follow return the vehicle to on-board mode
        if isinstance(msg, Command) and not self.probing:
            up = self._uplink()
            if up is not None:
                self.counters["uplinks_sent"] += 1
                self._last_uplink = up
                return super()._send(up, None)
            self.counters["uplink_fallback_commands"] += 1
        return super()._send(msg, why)

    def _uplink(self) -> NavUplink | None:
        """The NAV_UPLINK for this TELEMETRY frame, or None without a sample.

        In flight a frame without a fresh sample still gets an uplink, with the
        last sample sent (the vehicle fuses a sample once, so it only refreshes
        the reference): a COMMAND would switch the vehicle to ground mode.
        """
        tel, s = self._tel, self._sample
        if s is None and self.phase in _COMMANDING:
            s = self._last_sample
        if tel is None or s is None:
            return None
        self._last_sample = s
        if s.vehicle_clock and s.t_us is not None:
            t_meas = s.t_us
        else:  # no vehicle clock: its age on the ground, from this frame's time (the downlink delay unseen)
            t_meas = (tel.time_us - int(round(self._sample_age_s * 1e6))) & 0xFFFFFFFF
        ref, vel, acc, yaw = self._reference(tel, s)
        pos_sigma, vel_sigma = uplink_sigmas(s, self.onboard)
        return NavUplink(
            t_meas & 0xFFFFFFFF,
            tel.time_us & 0xFFFFFFFF,
            _f3(s.pos),
            _f3(s.vel),
            pos_sigma,
            vel_sigma,
            _f3(ref),
            _f3(vel),
            _f3(acc),
            float(yaw),
        )

    def _reference(self, tel: Telemetry, s: PositionSample):
        """(ref_pos, ref_vel, ref_acc, ref_yaw) at this frame's vehicle time."""
        ctl = self.controller
        raw = _raw_target(ctl)
        if self.phase not in _COMMANDING or raw is None or self.last_target is None:
            self._prev = None
            return s.pos, np.zeros(3), np.zeros(3), 0.0  # on the ground, not flying: hold where it is
        raw = np.asarray(raw, dtype=np.float64).reshape(-1, 3)[0].copy()
        vel = np.zeros(3)
        acc = np.zeros(3)
        if self._prev is not None:
            dt = u32_diff_us(tel.time_us, self._prev[0]) * 1e-6
            if dt > 0:
                vel = (raw - self._prev[1]) / dt
                acc = np.clip((vel - self._prev[2]) / dt, -_ACC_MAX, _ACC_MAX)
        self._prev = (tel.time_us, raw, vel)
        if isinstance(ctl, TrackController):  # its memory's a_ref: smooth, what its observation sees
            acc = np.clip(ctl.mem.a[0], -_ACC_MAX, _ACC_MAX)
        bias = np.zeros(3)
        integ = getattr(ctl, "integrator", None)
        if integ is not None and integ.bias.shape[0] == 1:
            bias = integ.bias[0]
        head = getattr(ctl, "heading_ref", None)
        yaw = float(head.psi[0]) if head is not None and head.psi.shape[0] == 1 else 0.0
        ref = raw + bias
        if not (np.isfinite(ref).all() and np.isfinite(vel).all() and np.isfinite(acc).all()):
            return s.pos, np.zeros(3), np.zeros(3), 0.0
        return ref, vel, acc, yaw


def _raw_target(ctl: Controller) -> np.ndarray | None:
    """This tick's target as the controller was given it, or None before its first tick."""
    if isinstance(ctl, TrackController):  # the memory's last reference position is this tick's target
        return ctl.mem.ref if ctl.started and ctl.mem.ref.shape[0] == 1 else None
    return getattr(ctl, "prev_target", None)


def _f3(v) -> tuple[float, float, float]:
    a = np.asarray(v, dtype=np.float64).reshape(3)
    return (float(a[0]), float(a[1]), float(a[2]))
