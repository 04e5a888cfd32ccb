"""``st3m link``: the ground station's I/O shell around :class:`st3m.link.supervisor.Supervisor`.

The shell opens the port (retrying for ``connect_timeout_s``), reads bytes,
decodes frames, polls the position source, and hands each TELEMETRY frame
(with the newest position sample and its age), each STATUS frame, each
corrupted frame and each operator input to the supervisor; it sends the
frames the supervisor returns, prints its events, writes its records to the
flight log and draws the status line. Everything the ground station decides
is the supervisor's (its module docstring has the phases).

The operator:

* **Ctrl-C** (or SIGTERM) in the air: **land here** (a controlled descent by
  the active controller, then DISARM on touchdown). **Ctrl-C again**: stop
  commanding; the vehicle's own failsafe holds, descends and disarms at
  touchdown. Once more: quit watching. Before the flight Ctrl-C just quits
  (while arming it disarms, on the ground).
* ``land`` + Enter (on a terminal): land here; the way out of the hold at the
  end of a trajectory that ends in the air (with ``--yes`` it lands by itself).
* ``kill`` + Enter: **emergency motor stop**, DISARM in the air: the vehicle
  falls. ``--kill-on-interrupt`` makes the first Ctrl-C do this instead of
  landing (for a test stand, or a vehicle whose landing you cannot trust).

A port that vanishes is reported and reopened every ``reconnect_period_s``
until it is back (the vehicle meanwhile fails safe by itself). No valid
TELEMETRY for ``telemetry_timeout_s`` is reported, with the number of
undecodable frames (many: a wrong baud rate or port). An unexpected error
(a bug) stops the commands (on the gear: ARM(0)) and ends :meth:`run` with a
:class:`St3mError` and its traceback in the flight log. A flight log that
cannot be written is reported once and the flight goes on without it. Every
exit writes the log's ``end`` record.
"""

from __future__ import annotations

import collections
import math
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from st3m.control.interface import Controller
from st3m.control.st3m_controller import ST3MController
from st3m.errors import St3mError
from st3m.flight.metrics import flight_metrics
from st3m.link.estimator import ATTITUDE_SOURCES
from st3m.link.guard import LinkGuard
from st3m.link.landing import LandConfig
from st3m.link.log import LOG_VERSION, LogWriter, to_flight_log
from st3m.link.onboard import OnboardSupervisor, check_mode
from st3m.link.port import LinkPort, PortLost
from st3m.link.position import UdpPositionSource, check_position_source, open_position_source
from st3m.link.prearm import PrearmLimits
from st3m.link.status import LoopStats, StatusLine
from st3m.link.supervisor import Operator, Output, Phase, Supervisor, SupervisorConfig
from st3m.planning.balancepath import BalanceConfig, config_for
from st3m.planning.trajectories import Trajectory
from st3m.protocol import AltSensors, Arm, Command, Decoder, ErrorKind, Status, Telemetry, encode
from st3m.protocol.messages import VehicleState
from st3m.sim.params import VehicleParams

__all__ = ["LinkConfig", "LinkResult", "GroundStation", "OPERATOR_WORDS"]

OPERATOR_WORDS = {"land": Operator.LAND, "kill": Operator.KILL}


@dataclass(frozen=True)
class LinkConfig:
    """Options of the ground station (times in the names' units; ``_s`` wall unless said)."""

    port: str
    position_source: str = "udp://127.0.0.1:14560"
    log: Path | None = None
    yes: bool = False
    baudrate: int = 115200
    healthy_frames: int = 20
    connect_timeout_s: float = 10.0  # first open; after a loss it retries until stopped
    reconnect_period_s: float = 0.25
    telemetry_timeout_s: float = 0.5  # silence reported after this
    arm_timeout_frames: int = 300  # give up arming after 3 s of telemetry
    tail_s: float = 15.0  # flight time after the planned path's end (as st3m eval), then land
    finish_hold_s: float = 1.0  # keep flying this long after the finish condition
    max_resends: int = 3
    status: bool = True
    balance: BalanceConfig | None = None  # default: BalancePath defaults with the controller's lead
    max_flight_s: float | None = None  # benchmarks: stop commanding after this much flight time
    attitude: str = "aided"  # or "onboard" (TELEMETRY quat); see st3m.link.estimator
    kill_on_interrupt: bool = False  # Ctrl-C stops the motors in the air (the vehicle falls)
    land_at_end: bool | None = None  # air-ending trajectory: land (True) or hold (False); None: = yes
    prearm: PrearmLimits = field(default_factory=PrearmLimits)
    landing: LandConfig = field(default_factory=LandConfig)
    console: bool = False  # read 'land' / 'kill' from stdin (a terminal)
    key: bytes | None = None  # the link key (SPEC.md section 8): authenticated frames only
    predict: bool = False  # ground mode with delay compensation (st3m.link.predictor)
    mode: str = "ground"  # or "onboard": NAV_UPLINKs, the policy flies on the vehicle (st3m.link.onboard)


@dataclass
class LinkResult:
    reason: str  # finished, interrupted, vehicle_disarmed, controller_failed, timeout, crashed, killed, ...
    metrics: dict[str, Any] | None
    counters: dict[str, int]
    stats: dict[str, Any]
    log: Path | None
    events: list[str] = field(default_factory=list)
    stats_obj: LoopStats | None = None
    touchdown_m_s: float | None = None  # hardest ground contact's descent speed
    crash: str | None = None  # the first crash's reason ("" none)
    link: dict[str, Any] | None = None  # the round trip, jitter and loss (st3m.link.rtt.RttFigures.record)

    @property
    def ok(self) -> bool:
        return self.reason == "finished"


class GroundStation:
    """One flight of ``controller`` through ``trajectory`` over the port in ``config``."""

    def __init__(
        self,
        config: LinkConfig,
        vehicle: VehicleParams,
        controller: Controller,
        trajectory: Trajectory,
        confirm: Callable[[], bool] | None = None,
        status: StatusLine | None = None,
    ) -> None:
        self.cfg = config
        self.vehicle = vehicle
        self.controller = controller
        self.confirm = confirm
        self.status = status or StatusLine(enabled=config.status)
        if config.attitude not in ATTITUDE_SOURCES:
            raise St3mError(f"attitude source must be one of {ATTITUDE_SOURCES}, got {config.attitude!r}")
        check_position_source(config.position_source)
        bal = config.balance if config.balance is not None else config_for(controller)
        scfg = SupervisorConfig(
            yes=config.yes or confirm is None, healthy_frames=config.healthy_frames,
            arm_timeout_frames=config.arm_timeout_frames, tail_s=config.tail_s,
            finish_hold_s=config.finish_hold_s, max_resends=config.max_resends,
            max_flight_s=config.max_flight_s, attitude=config.attitude,
            kill_on_interrupt=config.kill_on_interrupt,
            land_at_end=config.yes if config.land_at_end is None else config.land_at_end,
            prearm=config.prearm, landing=config.landing, position_source=config.position_source,
        )  # fmt: skip
        if check_mode(config.mode, controller) == "onboard":
            if config.predict:
                raise St3mError("--predict compensates the delay of ground mode; on board the vehicle "
                                "closes its own loop: drop --predict or fly --mode ground")  # fmt: skip
            self.sup: Supervisor = OnboardSupervisor(scfg, vehicle, controller, trajectory, bal)
        else:
            self.sup = Supervisor(scfg, vehicle, controller, trajectory, bal)
            if config.predict:
                from st3m.link.predictor import SmithPredictor

                self.sup.predictor = SmithPredictor(vehicle)
        self.traj = self.sup.traj
        self.planner = self.sup.player.planner  # the trajectory's schedule (the landing gets its own)
        self.port = LinkPort(config.port, config.baudrate)
        self.decoder = Decoder()
        self.guard = LinkGuard(config.key)
        self.stats = LoopStats()
        self._ops: collections.deque[Operator] = collections.deque()
        self._t0 = time.monotonic()
        self.events: list[str] = []
        self.log = LogWriter(config.log, self._t0, on_error=self._log_failed)
        self.last_tel_wall = 0.0
        self.silent = 0  # reported: 0 nothing, 1 no telemetry, 2 no valid telemetry but undecodable frames
        self.bad_frames = 0  # CRC/framing errors since the last valid TELEMETRY
        self.counters = self.sup.counters
        self.counters.update(rx_refused=0, foreign_acks=0)  # the guard's (st3m.link.guard)
        self.pos_src: UdpPositionSource | None = None
        self._asked = False
        self._console_started = False
        self._done: str | None = None
        self._error: str | None = None

    @property
    def phase(self) -> Phase:
        return self.sup.phase

    # ------------------------------------------------------------------ public
    def request_stop(self) -> None:
        """The programmatic Ctrl-C (see the module docstring: in the air it lands first)."""
        self._ops.append(Operator.INTERRUPT)

    def operator(self, word: str) -> None:
        """The operator typed ``word``: ``land`` or ``kill`` (anything else is reported and ignored)."""
        op = OPERATOR_WORDS.get(word.strip().lower())
        if op is None:
            if word.strip():
                self._event("unknown_input", f"unknown command {word.strip()!r}: type 'land' or 'kill'")
            return
        self._ops.append(op)

    def run(self) -> LinkResult:
        """Fly; returns the result, or raises :class:`St3mError` (also for an unexpected error).

        Whatever the exit, the vehicle is left as the module docstring says and
        the flight log ends with its ``end`` record (reason, error).
        """
        meta = {
            "version": LOG_VERSION,
            "controller": getattr(self.controller, "name", type(self.controller).__name__),
            "trajectory": self.traj.name,
            "port": self.cfg.port,
            "position_source": self.cfg.position_source,
            "vehicle": self.vehicle.name,
            "gear_height_m": self.vehicle.geometry.gear_height_m,
            "ref_duration": self.traj.duration,
            "ref_end": [float(x) for x in self.traj.end],
            "planner_duration": self.planner.L.duration,
            "lead_s": self.planner.L.config.lead_s,
            "attitude": self.cfg.attitude,
            "predict": self.cfg.predict,
            "mode": self.cfg.mode,
        }
        if isinstance(self.controller, ST3MController):  # what wraps the policy, for the flight's record
            meta.update(self.controller.record())
        pol = getattr(self.controller, "policy", None)
        owner = getattr(pol, "__self__", None)
        if owner is not None and hasattr(owner, "run_id"):
            meta["policy"] = {"path": str(owner.path), "run_id": owner.run_id}
        self.log.write("meta", **meta)
        reason = "aborted"
        error: St3mError | None = None
        bug: Exception | None = None
        restore = self._install_signals()
        try:
            try:
                self.pos_src = open_position_source(self.cfg.position_source)
                self._connect_first()
                reason = self._loop()
            except _Stop as s:
                reason = s.reason
            except KeyboardInterrupt:  # no handler of ours (not the main thread)
                reason = "interrupted"
            except St3mError as exc:  # a clear error: the port never opened, the vehicle refused to arm, ...
                reason, error = "error", exc
            except Exception as exc:  # a bug: reported below, never answered with ARM(0) in the air
                reason, bug = "internal_error", exc
                self._record_bug(exc)
            left = self._leave(reason)
            if bug is not None:
                error = self._bug_error(bug, left)
        finally:
            restore()
            self.port.close()
            if self.pos_src is not None:
                self.pos_src.close()
            metrics = None
            if self.sup.ticks:
                fl = to_flight_log([{"k": "meta", **meta}] + self.sup.ticks)
                metrics = flight_metrics(fl)[0]
            crash = self.sup.crash[1] if self.sup.crash is not None else ""
            self.log.write(
                "end",
                reason=reason,
                error=None if error is None else str(error),
                phase=self.sup.phase.value,
                metrics=metrics,
                touchdown_m_s=self.sup.touchdown_m_s,
                touchdowns=self.sup.touchdowns.speeds,
                crash=crash,
                counters=self.counters,
                stats=self.stats.summary(),
                link=self.sup.rtt.figures().record(),
            )
            self.log.close()
            self.status.close()
        if error is not None:
            raise error from bug
        return LinkResult(reason, metrics, dict(self.counters), self.stats.summary(), self.cfg.log,
                          self.events, self.stats, self.sup.touchdown_m_s, crash,
                          self.sup.rtt.figures().record())  # fmt: skip

    # ------------------------------------------------------------------ operator
    def _install_signals(self) -> Callable[[], None]:
        """Ctrl-C and SIGTERM become operator interrupts (main thread only); returns the undo."""
        if threading.current_thread() is not threading.main_thread():
            return lambda: None
        old = {}
        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, lambda *_: self._ops.append(Operator.INTERRUPT))

        def restore() -> None:
            for s, h in old.items():
                signal.signal(s, h)

        return restore

    def _start_console(self) -> None:
        if not self.cfg.console or self._console_started:
            return
        self._console_started = True

        def read() -> None:
            for line in sys.stdin:
                self.operator(line)

        threading.Thread(target=read, daemon=True, name="st3m-link-console").start()

    def _ask(self) -> None:
        try:
            ok = bool(self.confirm()) if self.confirm is not None else True
        except Exception:
            ok = False
        self._ops.append(Operator.CONFIRM_YES if ok else Operator.CONFIRM_NO)

    def _drain_operator(self) -> None:
        while self._ops:
            self._apply(self.sup.on_operator(self._ops.popleft()))

    # ------------------------------------------------------------------ applying outputs
    def _apply(self, out: Output) -> None:
        """Send, log and show ``out``; a lost port is raised after the rest is applied."""
        lost: PortLost | None = None
        for f in out.frames:
            if lost is None:
                try:
                    self.port.write(encode(f.msg, f.seq, self.guard.sign(f.msg, f.seq)))
                except PortLost as exc:
                    lost = exc
            if f.why is not None:
                m = f.msg
                vals = [*m.throttle, *m.tilt] if isinstance(m, Command) else [getattr(m, "arm", None)]
                kind = "command" if isinstance(m, Command) else type(m).__name__.lower()
                extra = {} if lost is None else {"sent": False}
                self.log.write("cmd", seq=f.seq, type=kind, values=vals, why=f.why, **extra)
        try:
            self._apply_rest(out)
        finally:
            if lost is not None:
                raise lost

    def _apply_rest(self, out: Output) -> None:
        for kind, rec in out.records:
            self.log.write(kind, **rec)
        for ev in out.events:
            self._event(ev.what, ev.msg)
        if out.ask and not self._asked:
            self._asked = True
            threading.Thread(target=self._ask, daemon=True).start()
        if self.sup.phase in (Phase.ARM, Phase.FLY):
            self._start_console()  # after the arm prompt: both would read stdin
        if out.error is not None and self._error is None:
            self._error = out.error
        if out.done is not None and self._done is None:
            self._done = out.done

    def _log_failed(self, msg: str) -> None:
        """The flight log's writer gave up (disk full, ...): say so once; the flight goes on."""
        self.events.append("log_failed")
        self.status.event(f"{msg}; the flight goes on")

    def _event(self, what: str, msg: str) -> None:
        self.events.append(what)
        self.log.write("event", what=what, msg=msg)
        self.log.flush()
        self.status.event(msg)

    # ------------------------------------------------------------------ connecting
    def _connect_first(self) -> None:
        self.status.event(f"opening {self.cfg.port}")
        deadline = time.monotonic() + self.cfg.connect_timeout_s
        while not self.port.try_open():
            if Operator.INTERRUPT in self._ops:
                raise _Stop("interrupted")
            if time.monotonic() > deadline:
                raise St3mError(
                    f"cannot open {self.cfg.port}: {self.port.last_error}. Is the vehicle "
                    "(or `st3m sim-device`) running? Check the path or URL "
                    "(a pty, /dev/ttyACM0, /dev/rfcomm0, socket://HOST:PORT)"
                )
            time.sleep(self.cfg.reconnect_period_s)
        self.last_tel_wall = time.monotonic()
        self._event("opened", f"{self.cfg.port} open; waiting for healthy telemetry (pre-arm checks)")

    def _reconnect(self, err: str) -> None:
        self.counters["link_losses"] += 1
        self._event(
            "link_lost",
            f"LINK LOST ({err}); the vehicle fails safe on its own. "
            f"Reopening {self.cfg.port} every {self.cfg.reconnect_period_s:g} s ...",
        )
        tries = 0
        while not self.port.try_open():
            try:
                self._drain_operator()  # nothing can be sent: the port is closed
            except PortLost:
                pass
            if self._done is not None:
                return
            tries += 1
            if self.status.due():
                self.status.show(
                    f"LINK LOST: reopening {self.cfg.port} (attempt {tries}: {self.port.last_error})"
                )
            time.sleep(self.cfg.reconnect_period_s)
        self.counters["reopens"] += 1
        self.decoder.reset()
        self.last_tel_wall = time.monotonic()
        self.silent, self.bad_frames = 0, 0
        self._event("reopened", f"{self.cfg.port} reopened after {tries} attempts; waiting for telemetry")

    # ------------------------------------------------------------------ loop
    def _loop(self) -> str:
        port = self.port
        while True:
            try:
                self._drain_operator()
                if self._done is None and port.wait_readable(0.05):
                    data = port.read()
                    if data:
                        t_rx = time.perf_counter()
                        t_a = time.perf_counter_ns()
                        events = self.decoder.feed_events(data)
                        decode_us = (time.perf_counter_ns() - t_a) / 1000 / max(1, len(events))
                        for ev in events:
                            self._on_frame(ev, t_rx, decode_us)
                            if self._done is not None:
                                break
                if self._done is None:
                    self._idle_checks()  # also while bytes arrive: garbage is not telemetry
            except PortLost as exc:
                self._reconnect(str(exc))
            if self._done is not None:
                if self._error is not None:
                    raise St3mError(self._error)
                return self._done

    def _idle_checks(self) -> None:
        now = time.monotonic()
        if now - self.last_tel_wall > self.cfg.telemetry_timeout_s:
            level = 2 if self.bad_frames else 1
            if level > self.silent:
                self.silent = level
                t = f"{self.cfg.telemetry_timeout_s:g} s on {self.cfg.port}"
                if self.bad_frames:
                    msg = (
                        f"no valid telemetry for {t}, {self.bad_frames} CRC/framing errors: wrong baud rate "
                        f"or port? (--baud {self.cfg.baudrate} must match the firmware's ST3M_LINK_BAUD)"
                    )
                else:
                    msg = f"no telemetry for {t}"
                self._event("silent", msg)
        if self.status.due():
            self._show()

    def _on_frame(self, ev, t_rx: float, decode_us: float) -> None:
        if isinstance(ev, ErrorKind):
            self.bad_frames += 1
            self._apply(self.sup.on_bad_frame(ev))
            return
        ok, guard_events = self.guard.accept(ev, self._now_us())
        self.counters["rx_refused"] = self.guard.counts["rx_refused"]
        self.counters["foreign_acks"] = self.guard.counts["foreign_acks"]
        for g in guard_events:
            self._event(g.what, g.msg)
        if not ok:
            return
        msg = ev.message
        if isinstance(msg, Status):
            self._apply(self.sup.on_status(ev.seq, msg))
        elif isinstance(msg, Telemetry):
            self._on_telemetry(ev.seq, msg, t_rx, decode_us)
        elif isinstance(msg, AltSensors):
            self.sup.on_alt_sensors(msg)
        # an uplink message type echoed back: ignore

    def _now_us(self) -> int:
        return int((time.monotonic() - self._t0) * 1e6)

    def _on_telemetry(self, seq: int, tel: Telemetry, t_rx: float, decode_us: float) -> None:
        self.last_tel_wall = time.monotonic()
        self.bad_frames = 0
        if self.silent:
            self.silent = 0
            self._event("telemetry_back", "telemetry is back")
        self.stats.arrival(t_rx, tel.time_us)
        self.log.write("tel", seq=seq, t_us=tel.time_us, acc=list(tel.accel), gyro=list(tel.gyro),
                       quat=list(tel.quat), lcs=tel.last_cmd_seq, state=tel.state,
                       flags=tel.flags)  # fmt: skip
        self._drain_operator()  # an interrupt that arrived meanwhile decides this frame's answer
        if self._done is not None:
            return
        src = self.pos_src
        sample = src.poll() if src is not None else None
        age = src.age_s() if src is not None else math.inf
        timing0 = self.sup.timing
        out = self.sup.on_telemetry(seq, tel, sample, age)
        if self.sup.timing is not None and self.sup.timing is not timing0:
            self.stats.tick(decode_us, *self.sup.timing, cpu=self.sup.cpu_timing)
        self._apply(out)
        if self.status.due():
            self._show()

    # ------------------------------------------------------------------ leaving
    def _leave(self, reason: str) -> str:
        """Leave the vehicle safe at the end of :meth:`run`; returns what was done, for the user."""
        if self.sup.phase is Phase.DONE:
            return ""
        out, what = self.sup.leave(reason)
        if not out.frames:
            for ev in out.events:
                self._event(ev.what, ev.msg)
            return what
        if not self.port.is_open:
            self._event(
                "disarm_failed", "cannot send DISARM: the port is gone (the vehicle fails safe on its own)"
            )
            return "the port was gone: nothing could be sent"
        try:
            self._apply(out)
            deadline = time.monotonic() + 0.5
            while time.monotonic() < deadline:
                if not self.port.wait_readable(0.02):
                    continue
                for ev in self.decoder.feed(self.port.read()):
                    if not self.guard.accept(ev, self._now_us())[0]:
                        continue
                    if isinstance(ev.message, Telemetry):
                        self.sup.vstate = ev.message.state
                        if ev.message.state == VehicleState.DISARMED:
                            self._event("disarmed", f"{reason}: DISARM sent, vehicle DISARMED")
                            return what
                        self._apply(Output(frames=[self.sup.frame(Arm(0), "disarm")]))
            self._event("disarm_unconfirmed", f"{reason}: DISARM sent, no DISARMED telemetry within 0.5 s")
        except PortLost as exc:
            self._event("disarm_failed", f"port lost while disarming: {exc}")
        return what

    def _record_bug(self, exc: Exception) -> None:
        tb = "".join(traceback.format_exception(exc))
        self.events.append("internal_error")
        self.log.write("event", what="internal_error", msg=f"{type(exc).__name__}: {exc}", traceback=tb)
        self.log.flush()

    def _bug_error(self, exc: Exception, left: str) -> St3mError:
        frames = traceback.extract_tb(exc.__traceback__)
        where = f" at {Path(frames[-1].filename).name}:{frames[-1].lineno}" if frames else ""
        logged = self.cfg.log is not None and not self.log.failed
        log = f"; the traceback is in the flight log {self.cfg.log}" if logged else ""
        return St3mError(
            f"unexpected error in the {self.sup.phase.value} phase: {type(exc).__name__}: {exc}{where}. "
            + (f"{left[0].upper()}{left[1:]}. " if left else "")
            + f"This is a bug in st3m: please report it{log}"
        )

    # ------------------------------------------------------------------ status
    def _show(self) -> None:
        st = self.sup.last_status
        dev = (
            f"vehicle {st.frames_ok} ok {st.crc_errors} crc {st.framing_errors} frm "
            f"{st.rejected_commands} rej"
            if st
            else "vehicle: no STATUS yet"
        )
        c = self.counters
        txt = (
            f"{self.sup.status_text()} | loop {self.stats.rate_hz:6.1f} Hz "
            f"jitter p99 {self.stats.recent_jitter_p99_ms():.2f} ms | rx {c['telemetry']} tel "
            f"{c['rx_crc_errors']} crc {c['rx_framing_errors']} frm | {self.sup.rtt.figures().text()} | "
            f"{dev} | "
            f"{getattr(self.controller, 'name', '')}"
        )
        self.status.show(txt)


class _Stop(Exception):
    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason
