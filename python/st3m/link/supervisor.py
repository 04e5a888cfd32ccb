"""The ground station's logic: a pure state machine from (telemetry, position, time, operator) to outputs.

:class:`Supervisor` has one :class:`Phase` at a time and one telemetry
handler per phase. Its inputs are a TELEMETRY frame with the newest position
sample and that sample's wall age (:meth:`Supervisor.on_telemetry`), a STATUS
frame, a corrupted frame, and the operator's word (:meth:`Supervisor.on_operator`:
Ctrl-C, ``land``, ``kill``, the answer to the arm prompt). Each returns an
:class:`Output`: the frames to send (sequence numbers assigned), events for
the operator, records for the flight log, and whether the run is over. It
reads no port, clock or terminal: the shell (:mod:`st3m.link.loop`) does,
and the tests step it with made-up frames.

Phases::

    WAIT --pre-arm checks pass for healthy_frames--> CONFIRM --yes--> ARM --ARMED--> FLY
    FLY --the plan ends on the ground--> LAND (sinking on below the estimated ground)
    FLY --finished in the air--> HOLD (at the last point) --operator: land / --yes--> LAND
    FLY | HOLD --Ctrl-C, land, a time-out--> LAND --the land detector: LANDED--> DISARM
    LAND --Ctrl-C again--> WATCH (no commands: the firmware's failsafe lands) --DISARMED--> DONE
    any armed phase --operator: kill--> DISARM (motors stop, in the air too) --> WATCH (until at rest)
    FLY | HOLD | LAND --controller failed, inverted in the air--> WATCH

Every TELEMETRY frame is answered by exactly one COMMAND in WAIT, CONFIRM,
ARM (the idle command, so the link is fresh when ARM(1) arrives), FLY, HOLD
and LAND; by ARM(0) in DISARM; by nothing in WATCH. A vehicle that is not
DISARMED when the supervisor first sees it is not commanded at all: the run
ends with an error (its own failsafe, or another ground station, has it).
ARM(0) is sent only in ARM (on the ground), after a touchdown, after a crash
on the ground, or when the operator asks for ``kill`` (``--kill-on-interrupt``
makes Ctrl-C mean kill).

In every armed phase each position sample is judged as :mod:`st3m.flight.crash`
judges a simulated one (ground impact faster than 2 m/s, inverted) and each
ground contact's descent speed is kept (:class:`~st3m.link.landing.Touchdowns`),
so the summary tells a crash whatever ended the flight.

Landed is the land detector's word (:mod:`st3m.control.touchdown`, the C
core's ``st3m_land`` on each TELEMETRY's IMU: an impact, stillness, then a
throttle probe), never the estimate's altitude, which a GPS-class source has
a metre off; the altitude is only its hint. While it probes, the COMMAND's
throttles are the probe level. It is fed in every commanding phase and
probes only in LAND, so a plan that meets the ground early (the estimate
high) still runs to its end, and its landing probes at once on the impact it
kept.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from st3m.control.interface import Controller
from st3m.control.touchdown import LandVerdict, Touchdown, own_landing
from st3m.flight.crash import CRASH_REASONS, crash_codes
from st3m.link.control_tick import ReferencePlayer, checked_command
from st3m.link.estimator import estimate, u32_diff_us
from st3m.link.landing import Touchdowns, landing_trajectory, resting, with_takeoff
from st3m.link.navstate import GroundNav
from st3m.link.phases import Event, Frame, Operator, Output, Phase, SupervisorConfig, state_name
from st3m.link.position import PositionSample
from st3m.link.prearm import Refusal, link_reasons, prearm_reasons
from st3m.link.prearm_nav import accuracy_text, nav_reasons
from st3m.link.predictor import SmithPredictor
from st3m.link.rtt import RttMeter, seq_diff16
from st3m.planning.balancepath import BalanceConfig, BalancePlanner
from st3m.planning.trajectories import Trajectory
from st3m.protocol.codec import ErrorKind
from st3m.protocol.messages import (
    AltSensors,
    Arm,
    ArmRefusal,
    Command,
    Message,
    NavUplink,
    Status,
    Telemetry,
    VehicleState,
    arm_refusal_reason,
)
from st3m.sim.actions import ActionMap
from st3m.sim.params import VehicleParams
from st3m.sim.trim import hover_trim

__all__ = ["Phase", "Operator", "Frame", "Event", "Output", "SupervisorConfig", "Supervisor", "state_name"]

FINISH_RADIUS_M = 0.5
FINISH_SPEED_M_S = 0.5
BAD_TICKS_MAX = 50  # 0.5 s of invalid controller output at 100 Hz: the controller has failed
ARM_RESEND_FRAMES = 10  # ARM(1) every 10th frame while arming
DISARM_FRAMES = 50  # ARM(0) frames (0.5 s) without DISARMED before giving up
WATCH_REST_S = 10.0  # after a kill: watch the fall this long (vehicle time) at most
RTT_RECORD_FRAMES = 100  # a "link" record (round trip, jitter, loss) every 100 TELEMETRY frames
_AIR_M = 0.5  # m above resting on the gear: "in the air" for the crash and end decisions


_ARMED_PHASES = (Phase.ARM, Phase.FLY, Phase.HOLD, Phase.LAND, Phase.WATCH)
_COMMANDING = (Phase.FLY, Phase.HOLD, Phase.LAND)


class Supervisor:
    """One flight of ``controller`` through ``trajectory`` (see the module docstring).

    ``trajectory`` gets a climb from the ground in front when it starts in the
    air (:func:`~st3m.link.landing.with_takeoff`); it and the landing are played
    through BalancePath with ``balance`` (the controller's lead). ``perf_ns``
    (wall) and ``cpu_ns`` (this thread's CPU time, which a busy machine's
    preemption does not inflate) are read only to measure the compute of each
    stage (for the loop statistics); they decide nothing.
    """

    def __init__(
        self,
        config: SupervisorConfig,
        vehicle: VehicleParams,
        controller: Controller,
        trajectory: Trajectory,
        balance: BalanceConfig,
        perf_ns: Callable[[], int] = time.perf_counter_ns,
        cpu_ns: Callable[[], int] = time.thread_time_ns,
    ) -> None:
        self.cfg = config
        self.vehicle = vehicle
        self.gear = vehicle.geometry.gear_height_m
        self.controller = controller
        self.traj = with_takeoff(trajectory)
        self.balance = balance
        self.player = ReferencePlayer(controller, BalancePlanner.plan(self.traj, balance))
        self.amap = ActionMap.from_vehicle(vehicle)
        mu = float(np.mean(hover_trim(vehicle).mu))
        self.idle = Command((0.0, 0.0, 0.0), (mu, mu))
        self.touch = Touchdown(hover_trim(vehicle).command[0:3], self.gear)  # the land detector
        self.probing = False  # this tick's COMMAND is the land detector's throttle probe
        self._probe_seq0: int | None = None  # the seq of this probe's first COMMAND
        self.perf_ns = perf_ns
        self.cpu_ns = cpu_ns
        # the estimate: st3m_nav; landed, the centre of gravity rests gear_height_m above the ground (z = 0)
        self.nav = GroundNav(rest_height_m=-self.gear) if config.attitude == "aided" else None
        self.nav_text = ""  # the status line's accuracy part (aided)
        self.phase = Phase.WAIT
        self.reason = "finished"  # why the flight ends (when it ends normally)
        self.seq = 0
        self.rtt = RttMeter()  # the link's round trip, jitter and loss (st3m.link.rtt)
        self._tel_t_us: int | None = None  # the TELEMETRY instant the frames being sent answer
        self.predictor: SmithPredictor | None = None  # delay compensation (st3m.link.predictor), or none
        self.vstate: int | None = None
        self.healthy = 0
        self.refusals: list[Refusal] = []
        self._refusal_keys: tuple[str, ...] = ()
        self.last_status: Status | None = None
        self.t0_us: int | None = None
        self.flight_t = 0.0
        self.last_cmd: Command | None = None
        self.last_target: np.ndarray | None = None
        self.last_pos: np.ndarray | None = None
        self.last_vel: np.ndarray | None = None
        self.resends = 0
        self.bad_ticks = 0
        self.arm_frames = 0
        self.arm_rejected0: int | None = None
        self.vrefusal: int = ArmRefusal.NONE  # the ArmRefusal of the last telemetry before this one
        self.arm_refusal0: int = ArmRefusal.NONE  # ... when arming began, then the last one reported
        self.disarm_frames = 0
        self.finished_at: float | None = None
        self.watch_until_rest = False
        self.disarmed_at: float | None = None
        self.pos_err = math.nan
        self.ticks: list[dict[str, Any]] = []
        self.touchdowns = Touchdowns(self.gear)
        self.crash: tuple[float, str] | None = None  # (flight time, reason) of the first crash
        self._failsafe_reported = False
        self.timing: tuple[float, float, float] | None = None  # estimate, policy, encode us of the last tick
        self.cpu_timing: tuple[float, float] | None = None  # CPU us of the last tick: policy, all three
        self.counters = {
            "telemetry": 0,
            "status": 0,
            "rx_crc_errors": 0,
            "rx_framing_errors": 0,
            "commands_sent": 0,
            "resends": 0,
            "bad_commands": 0,
            "stale_position": 0,
            "caught_up_ticks": 0,  # control periods run for lost TELEMETRY frames (see _catch_up)
            "link_losses": 0,
            "reopens": 0,
        }
        self._handlers = {
            Phase.WAIT: self._on_wait,
            Phase.CONFIRM: self._on_confirm,
            Phase.ARM: self._on_arm,
            Phase.FLY: self._on_fly,
            Phase.HOLD: self._on_hold,
            Phase.LAND: self._on_land,
            Phase.DISARM: self._on_disarm,
            Phase.WATCH: self._on_watch,
            Phase.DONE: lambda *a: None,
        }

    # ------------------------------------------------------------------ inputs
    def on_telemetry(
        self, seq: int, tel: Telemetry, sample: PositionSample | None, sample_age_s: float
    ) -> Output:
        """One TELEMETRY frame, with the newest position sample (None: none) and its wall age (s)."""
        out = Output()
        self.counters["telemetry"] += 1
        self.rtt.telemetry(seq, tel.time_us, tel.last_cmd_seq)
        self._tel_t_us = tel.time_us
        if self.counters["telemetry"] % RTT_RECORD_FRAMES == 0:
            out.records.append(("link", {"t_us": tel.time_us, **self.rtt.figures().record()}))
        prev, self.vstate = self.vstate, tel.state
        if prev is not None and prev != tel.state:
            out.records.append(("event", {"what": "vehicle_state", "msg": state_name(tel.state)}))
        self.resends = 0
        if self.nav is not None:
            self.nav.update(tel, sample, sample_age_s)
            if self.counters["telemetry"] % 100 == 1:  # the filter's and the source's accuracy, 1 Hz
                acc = self.nav.accuracy(tel)
                if acc is not None:
                    hs = self.nav.height_sensors()
                    self.nav_text = accuracy_text(acc) + f" baro {hs['baro']} range {hs['range']}"
                    out.records.append(("nav", {"t_us": tel.time_us, **acc.as_dict(), **hs}))
        self._out = out
        self._handlers[self.phase](seq, tel, sample, sample_age_s)
        self.vrefusal = tel.arm_refusal
        del self._out
        return out

    def on_alt_sensors(self, alt: AltSensors) -> None:
        """One ALT_SENSORS frame: the height sensors, for the navigation filter (none: ignored)."""
        if self.nav is not None:
            self.nav.update_alt(alt)

    def on_status(self, seq: int, st: Status) -> Output:
        out = Output()
        self.counters["status"] += 1
        self.rtt.downlink(seq)
        self.rtt.status(st.frames_ok)
        self.last_status = st
        out.records.append(
            (
                "status",
                {
                    "seq": seq,
                    "t_us": st.time_us,
                    "frames_ok": st.frames_ok,
                    "crc_errors": st.crc_errors,
                    "framing_errors": st.framing_errors,
                    "rejected_commands": st.rejected_commands,
                    "loop_overruns": st.loop_overruns,
                    "battery_mv": st.battery_mv,
                },
            )
        )
        if self.phase is Phase.ARM and self.arm_rejected0 is not None:
            n = st.rejected_commands - self.arm_rejected0
            if n > 0:
                self.arm_rejected0 = st.rejected_commands
                out.events.append(
                    Event(
                        "arm_rejected",
                        f"the vehicle rejected {n} frame(s) while arming "
                        "(STATUS rejected count): it refuses ARM unless DISARMED with a "
                        "healthy IMU and a fresh idle COMMAND",
                    )
                )
        elif self.arm_rejected0 is None:
            self.arm_rejected0 = st.rejected_commands
        return out

    def on_bad_frame(self, kind: ErrorKind) -> Output:
        """A corrupted frame: in flight the last command is repeated (at most ``max_resends`` in a row)."""
        out = Output()
        self.counters["rx_crc_errors" if kind is ErrorKind.CRC else "rx_framing_errors"] += 1
        if self.phase in _COMMANDING and self.last_cmd is not None and self.resends < self.cfg.max_resends:
            self.resends += 1
            self.counters["resends"] += 1
            out.frames.append(self.frame(self.last_cmd, "resend"))
        return out

    def on_operator(self, op: Operator) -> Output:
        """The operator's word; what it does depends on the phase (module docstring)."""
        out = Output()
        p = self.phase
        if op is Operator.CONFIRM_YES or op is Operator.CONFIRM_NO:
            if p is not Phase.CONFIRM:
                return out
            if op is Operator.CONFIRM_NO:
                self._to(Phase.DONE)
                out.done = "declined"
            elif self.refusals:
                self._to(Phase.WAIT)
                self.healthy = 0
                out.events.append(
                    Event(
                        "unhealthy",
                        f"a pre-arm check failed before arming: {self.refusals[0].reason}; waiting again",
                    )
                )
            else:
                self._start_arming(out)
            return out
        if op is Operator.KILL:
            if p in _ARMED_PHASES:
                self._kill(out, "operator")
            else:
                out.events.append(Event("kill_ignored", f"kill: nothing to stop ({p.value}, not armed)"))
            return out
        if op is Operator.LAND:
            if p in (Phase.FLY, Phase.HOLD):
                self._start_landing(out, "land (asked for): ")
            else:
                out.events.append(Event("land_ignored", f"land: not flying ({p.value}); nothing to land"))
            return out
        # Operator.INTERRUPT
        if p in (Phase.WAIT, Phase.CONFIRM):
            self._to(Phase.DONE)
            out.done = "interrupted"
        elif p is Phase.ARM:
            self.reason = "interrupted"
            self._to_disarm(out, "interrupted while arming: disarming")
        elif p in (Phase.FLY, Phase.HOLD):
            self.reason = "interrupted"
            if self.cfg.kill_on_interrupt:
                self._kill(out, "Ctrl-C with --kill-on-interrupt")
            else:
                self._start_landing(out, "Ctrl-C: LANDING HERE. ")
        elif p is Phase.LAND:
            self.reason = "interrupted"
            self._to(Phase.WATCH)
            out.events.append(
                Event(
                    "stopped_commanding",
                    "Ctrl-C again: stopped commanding; the vehicle's "
                    "failsafe holds, descends and disarms at touchdown. Ctrl-C once more to "
                    "quit watching; type 'kill' to stop the motors",
                )
            )
        else:  # DISARM, WATCH, DONE: quit now (DISARM: the shell's leave() still sends ARM(0) on the gear)
            if p is not Phase.DISARM:
                self._to(Phase.DONE)
            out.done = self.reason if self.reason != "finished" else "interrupted"
        return out

    def leave(self, reason: str) -> tuple[Output, str]:
        """What to send when the run ends early (an error, a lost port): -> (output, what it means).

        Arming or disarming (on the ground): ARM(0). Flying: ARM(0) only when
        the newest sample saw the vehicle resting on its gear; otherwise
        nothing more is sent and the vehicle's failsafe holds, descends and
        disarms at touchdown.
        """
        out = Output()
        p = self.phase
        on_gear = self.last_pos is not None and resting(self.last_pos, self.last_vel, self.gear)
        if p in (Phase.ARM, Phase.DISARM) or (p in _COMMANDING and on_gear):
            for _ in range(3):
                out.frames.append(self.frame(Arm(0), "disarm"))
            self._to(Phase.DISARM)
            return out, "DISARM was sent"
        if p in _COMMANDING:
            what = (
                "the ground station stopped commanding in the air; the vehicle fails safe on its own "
                "(hold, descend, disarm at touchdown)"
            )
            out.events.append(Event("stopped_commanding", f"{reason}: {what}"))
            self._to(Phase.DONE)
            return out, what
        return out, ""

    # ------------------------------------------------------------------ status
    def status_text(self) -> str:
        """The status line's phase part: what the vehicle is doing and what the operator may do."""
        p = self.phase
        vs = state_name(self.vstate)
        head = f"{p.name} t={self.flight_t:6.2f}s {vs}" + (f" {self.nav_text}" if self.nav_text else "")
        if p is Phase.WAIT:
            why = self.refusals[0].reason if self.refusals else ""
            return f"{head} pre-arm {self.healthy}/{self.cfg.healthy_frames} {why}"
        hint = {
            Phase.FLY: "Ctrl-C: land here",
            Phase.HOLD: "holding at the end: type 'land' or Ctrl-C to land",
            Phase.LAND: "Ctrl-C again: stop commanding (failsafe lands); 'kill': motors off",
            Phase.WATCH: "not commanding; Ctrl-C: quit; 'kill': motors off",
        }.get(p, "")
        return f"{head} pos err {self.pos_err:.2f} m" + (f" | {hint}" if hint else "")

    @property
    def touchdown_m_s(self) -> float | None:
        """The hardest ground contact's descent speed (m/s), None if none was seen."""
        return self.touchdowns.worst

    # ------------------------------------------------------------------ helpers
    def frame(self, msg: Message, why: str | None) -> Frame:
        """``msg`` with the next sequence number (counted when it is a COMMAND).

        COMMAND and NAV_UPLINK seqs are timed for the round trip: TELEMETRY's
        ``last_cmd_seq`` acknowledges either.
        """
        seq = self.seq
        self.seq = (self.seq + 1) & 0xFFFF
        self.rtt.frame_out()
        if isinstance(msg, (Command, NavUplink)) and self._tel_t_us is not None:
            self.rtt.sent(seq, self._tel_t_us)
        if isinstance(msg, Command):
            self.counters["commands_sent"] += 1
            if self._tel_t_us is not None and self.predictor is not None:
                self.predictor.sent(self._tel_t_us, (*msg.throttle, *msg.tilt))
        return Frame(seq, msg, why)

    def mode_name(self) -> str:
        """The mode flown, as the controllers' latency tables name it (st3m.control.latency)."""
        return "ground+predictor" if self.predictor is not None else "ground"

    def _send(self, msg: Message, why: str | None = None) -> int:
        f = self.frame(msg, why)
        self._out.frames.append(f)
        return f.seq

    def _event(self, what: str, msg: str) -> None:
        self._out.events.append(Event(what, msg))

    def _to(self, phase: Phase) -> None:
        self.phase = phase

    def _fresh(self, tel: Telemetry, sample: PositionSample | None, age_s: float) -> PositionSample | None:
        """The sample if it is fresh: its wall age, and its distance on the vehicle clock when it has one."""
        lim = self.cfg.prearm
        if sample is None or not age_s <= lim.position_stale_s:
            return None
        if sample.vehicle_clock and sample.t_us is not None:
            if abs(u32_diff_us(tel.time_us, sample.t_us)) > lim.position_stale_vehicle_us:
                return None
        return sample

    def _estimate(self, tel: Telemetry, sample: PositionSample | None, age_s: float):
        """The navigation filter's estimate (``aided``), or the fresh sample's with the on-board attitude."""
        if self.nav is not None:
            return self.nav.estimate(tel)
        fresh = self._fresh(tel, sample, age_s)
        return estimate(tel, fresh) if fresh is not None else None

    def _battery(self) -> int | None:
        return self.last_status.battery_mv if self.last_status is not None else None

    def _not_ours(self, tel: Telemetry) -> bool:
        if tel.state == VehicleState.DISARMED:
            return False
        # not ours: answering with the idle COMMAND would recover a failsafe to ARMED at zero throttle
        self._to(Phase.DONE)
        self._out.done = "error"
        self._out.error = (
            f"the vehicle is {state_name(tel.state)}, not DISARMED: st3m link will not take over a "
            "vehicle it did not arm, and sent it nothing. If its ground station was lost, its failsafe "
            "holds, descends and disarms at touchdown (firmware/README.md, 'States and transitions'); "
            "start st3m link again once it is DISARMED. If another ground station flies it, leave it be"
        )
        return True

    def _check(self, tel: Telemetry, sample: PositionSample | None, age_s: float) -> None:
        self.refusals = prearm_reasons(
            tel,
            sample,
            age_s,
            self.traj.start,
            self.gear,
            self._battery(),
            self.cfg.prearm,
            self.cfg.position_source,
        )
        if self.nav is not None:
            self.refusals += nav_reasons(self.nav.accuracy(tel), self.cfg.nav, self.cfg.position_source)
        f = self.rtt.figures()
        mode = self.mode_name()
        lat = getattr(self.controller, "latency", None)
        name = getattr(self.controller, "name", "the controller")
        self.refusals += link_reasons(f.rtt_ms, f.jitter_ms, f.samples, lat, mode, name, self.cfg.prearm)
        keys = tuple(r.key for r in self.refusals)
        if keys != self._refusal_keys:
            self._refusal_keys = keys
            if keys:
                self._event("prearm", "not arming: " + "; ".join(r.reason for r in self.refusals))

    # ------------------------------------------------------------------ pre-flight phases
    def _on_wait(self, seq: int, tel: Telemetry, sample, age_s: float) -> None:
        if self._not_ours(tel):
            return
        self._check(tel, sample, age_s)
        self.healthy = 0 if self.refusals else self.healthy + 1
        self._send(self.idle, "idle")
        if self.healthy >= self.cfg.healthy_frames:
            self._event("healthy", f"pre-arm checks passed ({self.healthy} frames in a row)")
            if self.cfg.yes:
                self._start_arming(self._out)
            else:
                self._to(Phase.CONFIRM)
                self._out.ask = True

    def _on_confirm(self, seq: int, tel: Telemetry, sample, age_s: float) -> None:
        if self._not_ours(tel):
            return
        self._check(tel, sample, age_s)
        self._send(self.idle, "idle")

    def _start_arming(self, out: Output) -> None:
        self._to(Phase.ARM)
        self.arm_frames = 0
        self.arm_rejected0 = self.last_status.rejected_commands if self.last_status is not None else None
        self.arm_refusal0 = self.vrefusal
        out.events.append(Event("arming", "arming"))

    def _on_arm(self, seq: int, tel: Telemetry, sample, age_s: float) -> None:
        if tel.state == VehicleState.ARMED:
            self._to(Phase.FLY)
            self.t0_us = tel.time_us
            self.controller.reset(1)
            self.player.restart()
            self._event(
                "armed",
                f"ARMED; flying {self.traj.name} with {getattr(self.controller, 'name', '')}"
                " (Ctrl-C lands; type 'kill' to stop the motors)",
            )
            self._on_fly(seq, tel, sample, age_s)  # the first ARMED frame is flight time 0, as in st3m eval
            return
        if tel.state != VehicleState.DISARMED:
            self._not_ours(tel)
            return
        if tel.arm_refusal != self.arm_refusal0:  # the vehicle says why it refused our ARM
            self.arm_refusal0 = tel.arm_refusal
            if tel.arm_refusal != ArmRefusal.NONE:
                self._event("arm_refused", "the vehicle refused ARM: " + arm_refusal_reason(tel.arm_refusal))
        if self.arm_frames % ARM_RESEND_FRAMES == 0:
            self._send(Arm(1), "arm")
        self._send(self.idle, "idle")
        self.arm_frames += 1
        if self.arm_frames > self.cfg.arm_timeout_frames:
            self._to(Phase.DONE)
            self._out.done = "error"
            self._out.error = (
                f"the vehicle refused to arm for {self.cfg.arm_timeout_frames / 100:g} s ("
                + (
                    arm_refusal_reason(tel.arm_refusal)
                    if tel.arm_refusal != ArmRefusal.NONE
                    else "it arms only with a healthy IMU, a fresh idle COMMAND and from DISARMED"
                )
                + "; see firmware/README.md, 'States and transitions')"
            )

    # ------------------------------------------------------------------ flight phases
    def _flight_time(self, tel: Telemetry) -> float:
        t = u32_diff_us(tel.time_us, self.t0_us) * 1e-6 if self.t0_us is not None else 0.0
        self.flight_t = t
        return t

    def _disarmed_in_flight(self, tel: Telemetry) -> bool:
        if tel.state != VehicleState.DISARMED:
            if tel.state in (VehicleState.FAILSAFE_HOLD, VehicleState.FAILSAFE_DESCEND):
                if not self._failsafe_reported:
                    self._failsafe_reported = True
                    self._event(
                        "failsafe",
                        f"vehicle in {state_name(tel.state)}; commanding on (it recovers "
                        "after 200 ms of fresh commands)",
                    )
            else:
                self._failsafe_reported = False
            return False
        self._event(
            "vehicle_disarmed",
            "the vehicle is DISARMED (failsafe descent ended, or disarmed on board); flight over",
        )
        self._to(Phase.DONE)
        self._out.done = "vehicle_disarmed" if self.reason == "finished" else self.reason
        return True

    def _observe(self, t: float, seq: int, tel: Telemetry, est, tgt, done, cmd_seq, cmd) -> bool:
        """Record one tick and judge it; True if it crashed now (the phase has been changed)."""
        p = est.state.pos[0]
        self.last_pos, self.last_vel = p.copy(), est.vel_ned.copy()
        ref = self.traj.at(t)
        self.pos_err = float(np.linalg.norm(p - ref))
        rec = {
            "k": "tick",
            "t": t,
            "tel_seq": seq,
            "t_us": tel.time_us,
            "pos": p.tolist(),
            "vel": est.vel_ned.tolist(),
            "vel_body": est.state.vel_body[0].tolist(),
            "quat": est.state.quat[0].tolist(),
            "omega": est.state.omega[0].tolist(),
            "target": None if tgt is None else tgt.tolist(),
            "ref": ref.tolist(),
            "done": bool(done),
            "cmd_seq": cmd_seq,
            "cmd": None if cmd is None else [*cmd.throttle, *cmd.tilt],
            "state": tel.state,
            "phase": self.phase.value,
        }
        if self.timing is not None and cmd is not None:
            rec["us"] = [round(x, 1) for x in self.timing]
        self.ticks.append(rec)
        self._out.records.append(("tick", {k: v for k, v in rec.items() if k != "k"}))
        v = self.touchdowns.update(t, p, est.vel_ned)
        if v is not None:
            self._event("touchdown", f"touchdown at t = {t:.2f} s, {v:.2f} m/s down")
        code = int(crash_codes(p, est.vel_ned, est.rotmat[2, 2], self.gear))
        if code == 0 or self.crash is not None:
            return False
        self.crash = (t, CRASH_REASONS[code])
        if self.phase is Phase.WATCH or self.phase is Phase.DISARM:  # the reason stays what ended the flight
            self._event("crashed", f"CRASH at t = {t:.2f} s ({CRASH_REASONS[code]})")
            return False
        self.reason = "crashed"
        if -float(p[2]) > self.gear + _AIR_M:  # inverted in the air: never cut the motors unasked
            self._to(Phase.WATCH)
            self._event(
                "crashed",
                f"CRASH at t = {t:.2f} s ({CRASH_REASONS[code]}) in the air: stopped "
                "commanding; the vehicle's failsafe holds, descends and disarms",
            )
        else:
            self._to_disarm(
                self._out, f"CRASH at t = {t:.2f} s ({CRASH_REASONS[code]}) on the ground: disarming"
            )
        return True

    def _control(self, seq: int, tel: Telemetry, sample, age_s: float):
        """Estimate, target, controller, COMMAND and the tick record -> (t, estimate, done) or None."""
        c_a, t_a = self.cpu_ns(), self.perf_ns()
        t = self._flight_time(tel)
        est = self._estimate(tel, sample, age_s)
        t_b, c_b = self.perf_ns(), self.cpu_ns()
        if est is None:
            self.counters["stale_position"] += 1
            if self.counters["stale_position"] % 50 == 1:
                self._event("stale_position", "no fresh position sample (or bad attitude): not commanding")
            return None
        n0 = self.player.caught_up
        state, t_ctrl = est.state, t
        if self.predictor is not None:  # the state (and the reference) one link delay ahead
            h_us = self.predictor.set_rtt(self.rtt.horizon_us())
            state, t_ctrl = self.predictor.predict(est.state, tel.time_us), t + h_us * 1e-6
        cmd, tgt, done = self.player.step(t_ctrl, state)
        self.counters["caught_up_ticks"] += self.player.caught_up - n0
        t_c, c_c = self.perf_ns(), self.cpu_ns()
        msg = checked_command(cmd, self.amap)
        if msg is not None:
            self.bad_ticks = 0
        else:
            self.counters["bad_commands"] += 1
            self.bad_ticks += 1
            if self.bad_ticks == 1:
                self._event(
                    "bad_command",
                    f"controller output {cmd.tolist()} is not a valid command: "
                    "repeating the last good one, resetting the controller",
                )
            self.controller.reset(1)
            if self.bad_ticks > BAD_TICKS_MAX:
                self._controller_failed(t, est)
                return None
            msg = self.last_cmd or self.idle
        msg = self._touchdown(t, tel, est, tgt, msg)
        cmd_seq = self._send(msg)
        if not self.probing:
            self._probe_seq0 = None
        elif self._probe_seq0 is None:
            self._probe_seq0 = cmd_seq
        self.last_cmd = msg
        self.last_target = tgt.copy()
        t_d, c_d = self.perf_ns(), self.cpu_ns()
        self.timing = ((t_b - t_a) / 1000, (t_c - t_b) / 1000, (t_d - t_c) / 1000)
        self.cpu_timing = ((c_c - c_b) / 1000, (c_d - c_a) / 1000)
        if self._observe(t, seq, tel, est, tgt, done, cmd_seq, msg):
            return None
        return t, est, bool(done)

    def _touchdown(self, t: float, tel: Telemetry, est, tgt, msg: Command) -> Command:
        """The land detector on this TELEMETRY's IMU -> the COMMAND to send (the probe's, while probing)."""
        was = self.touch.verdict
        # the probe acts once the vehicle has its COMMAND and flies it (not a failsafe): a round trip late
        acked = (
            self._probe_seq0 is not None
            and seq_diff16(tel.last_cmd_seq, self._probe_seq0) >= 0
            and tel.state == VehicleState.ARMED
        )
        v = self.touch.update(
            tel.time_us,
            tel.accel,
            tel.gyro,
            est.state.pos[0],
            np.asarray(tgt).reshape(3),
            self.phase is Phase.LAND,
            probe_acked=acked,
        )
        if self.touch.flown:  # up and away: from now on the detector decides landed, not the altitude
            own_landing(self.controller)
        self.probing = v is LandVerdict.PROBING
        if self.probing and was is not LandVerdict.PROBING:
            self._out.records.append(
                (
                    "event",
                    {"what": "land_probe", "t_us": tel.time_us, "msg": f"throttle probe at t = {t:.2f} s"},
                )
            )
        if not self.probing:
            return msg
        return Command(self.touch.probe(msg.throttle), msg.tilt)

    def _landed(self, t: float) -> bool:
        """DISARM when the land detector says LANDED (the motors stop on the gear)."""
        if self.touch.verdict is not LandVerdict.LANDED:
            return False
        info = self.touch.info()
        rec = {"what": "land_detected", "msg": f"land detector: LANDED ({info['probes']} probes)",
               "t_us": self.touch.landed_t_us, **info}  # fmt: skip
        self._out.records.append(("event", rec))
        self._to_disarm(
            self._out,
            f"landed at t = {t:.2f} s (impact, stillness, throttle probe): disarming",
            "landed_detected",
        )
        return True

    def _on_fly(self, seq: int, tel: Telemetry, sample, age_s: float) -> None:
        if self._disarmed_in_flight(tel):
            return
        r = self._control(seq, tel, sample, age_s)
        if r is None:
            return
        t, est, done = r
        p, v = est.state.pos[0], est.vel_ned
        end = self.traj.end
        if done and self.finished_at is None:
            if np.linalg.norm(p - end) <= FINISH_RADIUS_M and np.linalg.norm(v) <= FINISH_SPEED_M_S:
                self.finished_at = t
                self._event("finished", f"trajectory finished at t = {t:.2f} s")
        if self.cfg.max_flight_s is not None and t >= self.cfg.max_flight_s:
            self.reason = "time_limit"
            self._to(Phase.DONE)
            self._out.done = "time_limit"
            self._event(
                "time_limit",
                f"flight time limit {self.cfg.max_flight_s:g} s reached: stopped "
                "commanding (the vehicle's failsafe lands it)",
            )
            return
        if (
            done and -float(end[2]) - self.gear < _AIR_M
        ):  # the plan's own descent is over: sink on (no hover) until LANDED
            self._start_landing(self._out, "the trajectory ends on the ground: ", hold=False)
            return
        over = self.finished_at is not None and t >= self.finished_at + self.cfg.finish_hold_s
        timeout = t >= self.player.planner.L.duration + self.cfg.tail_s
        if not (over or timeout):
            return
        if timeout and self.finished_at is None:
            self.reason = "timeout"
            self._event("timeout", f"the vehicle did not finish within {self.cfg.tail_s:g} s after the plan")
        if resting(p, v, self.gear) and not self.touch.flown:
            self._to_disarm(self._out, "on the ground at the end, never having flown: disarming")
        elif resting(
            p, v, self.gear
        ):  # by the estimate only: the land detector decides (a GPS is a metre off)
            self._start_landing(self._out, "on the ground at the end by the estimate: ", hold=False)
        elif -float(end[2]) - self.gear < _AIR_M or timeout:
            self._start_landing(self._out, "not on the ground at the end: ")
        elif self.cfg.land_at_end if self.cfg.land_at_end is not None else self.cfg.yes:
            self._start_landing(self._out, "the trajectory ends in the air: ")
        else:
            self._to(Phase.HOLD)
            self._event(
                "hold",
                "the trajectory ends in the air: HOLDING at its last point. Type 'land' "
                "(or Ctrl-C) to land here; 'kill' stops the motors",
            )

    def _on_hold(self, seq: int, tel: Telemetry, sample, age_s: float) -> None:
        if self._disarmed_in_flight(tel):
            return
        self._control(seq, tel, sample, age_s)

    def _start_landing(self, out: Output, why: str, hold: bool = True) -> None:
        """Switch to the landing reference from where the vehicle (and its target) is now.

        ``hold=False`` skips the hover at the stop point (the vehicle is at the ground already).
        """
        pos = self.last_pos if self.last_pos is not None else self.traj.at(self.flight_t)
        vel = self.last_vel if self.last_vel is not None else np.zeros(3)
        # start at the current target (less the lead), so the target the controller sees does not jump
        lead = float(self.balance.lead_s)
        start = self.last_target - vel * lead if self.last_target is not None else pos
        cfg = self.cfg.landing if hold else replace(self.cfg.landing, brake_hold_s=0.0)
        if hold:  # begun in the air: an impact from the flight (a pull-up, the take-off) is no touchdown
            self.touch.rearm()
        land = landing_trajectory(start, vel, cfg)
        self.player.follow(BalancePlanner.plan(land, self.balance), self.flight_t)
        self._to(Phase.LAND)
        stop = land.end
        out.events.append(
            Event(
                "landing",
                f"{why}controlled landing at ({stop[0]:.1f}, {stop[1]:.1f}) m N/E "
                f"from {-float(pos[2]):.1f} m; Ctrl-C again: stop commanding (the failsafe "
                "lands it); type 'kill' to stop the motors (it falls)",
            )
        )

    def _on_land(self, seq: int, tel: Telemetry, sample, age_s: float) -> None:
        if self._disarmed_in_flight(tel):
            return
        r = self._control(seq, tel, sample, age_s)
        if r is None:
            return
        self._landed(r[0])

    def _to_disarm(self, out: Output, why: str, what: str = "disarming") -> None:
        self._to(Phase.DISARM)
        self.disarm_frames = 0
        out.events.append(Event(what, why))
        out.frames.append(self.frame(Arm(0), "disarm"))

    def _kill(self, out: Output, who: str) -> None:
        on_gear = self.last_pos is not None and resting(self.last_pos, self.last_vel, self.gear)
        in_air = self.phase is not Phase.ARM and not on_gear
        self.reason = "killed"
        self.watch_until_rest = in_air
        self._to(Phase.DISARM)
        self.disarm_frames = 0
        out.events.append(
            Event(
                "kill",
                f"EMERGENCY MOTOR STOP ({who}): DISARM sent" + ("; the vehicle falls" if in_air else ""),
            )
        )
        out.frames.append(self.frame(Arm(0), "kill"))

    def _on_disarm(self, seq: int, tel: Telemetry, sample, age_s: float) -> None:
        if tel.state == VehicleState.DISARMED:
            self._event("disarmed", "vehicle DISARMED")
            self.disarmed_at = self._flight_time(tel)
            if self.watch_until_rest:
                self._to(Phase.WATCH)
                self._on_watch(seq, tel, sample, age_s)
            else:
                self._to(Phase.DONE)
                self._out.done = self.reason
            return
        self._send(Arm(0), "kill" if self.reason == "killed" else "disarm")
        self._watch_tick(seq, tel, sample, age_s)
        self.disarm_frames += 1
        if self.disarm_frames > DISARM_FRAMES:
            self._event(
                "disarm_unconfirmed", f"DISARM sent, no DISARMED telemetry within {DISARM_FRAMES} frames"
            )
            self._to(Phase.DONE)
            self._out.done = self.reason

    def _watch_tick(self, seq: int, tel: Telemetry, sample, age_s: float) -> None:
        if self.t0_us is None:
            return
        t = self._flight_time(tel)
        est = self._estimate(tel, sample, age_s)
        if est is not None:
            self._observe(t, seq, tel, est, None, False, None, None)

    def _on_watch(self, seq: int, tel: Telemetry, sample, age_s: float) -> None:
        self._watch_tick(seq, tel, sample, age_s)
        if tel.state != VehicleState.DISARMED:
            return
        if not self.watch_until_rest:
            self._event("landed", "vehicle landed and DISARMED itself (failsafe descent)")
            self._to(Phase.DONE)
            self._out.done = self.reason
            return
        rest = self.last_pos is not None and resting(self.last_pos, self.last_vel, self.gear)
        waited = self.disarmed_at is not None and self.flight_t - self.disarmed_at >= WATCH_REST_S
        if rest or waited:
            self._event(
                "at_rest",
                "vehicle on the ground after the emergency stop"
                if rest
                else f"no rest seen within {WATCH_REST_S:g} s after the emergency stop",
            )
            self._to(Phase.DONE)
            self._out.done = self.reason

    def _controller_failed(self, t: float, est) -> None:
        """0.5 s without a valid command: stop commanding (the failsafe lands it), or disarm on the gear."""
        self.reason = "controller_failed"
        what = f"the controller gave no valid command for {BAD_TICKS_MAX / 100:g} s (t = {t:.2f} s)"
        if resting(est.state.pos[0], est.vel_ned, self.gear):
            self._to_disarm(self._out, f"{what}; on the ground: disarming", "controller_failed")
        else:
            self._to(Phase.WATCH)
            self._event(
                "controller_failed",
                f"{what}: no more commands; the vehicle's failsafe holds, descends and disarms at touchdown",
            )
