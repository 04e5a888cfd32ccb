"""``st3m link``: the ground station's control loop, driven by TELEMETRY arrival.

Phases: **connect** (open the port, retrying) -> **wait** (healthy
telemetry: IMU fault clear, attitude finite, vehicle disarmed, a fresh
position sample, for ``healthy_frames`` frames in a row) -> **confirm** (the
user says yes; ``--yes`` skips it) -> **arm** (ARM(1) until the vehicle
reports ARMED) -> **fly** -> **disarm** (ARM(0) until DISARMED) -> done.

Every TELEMETRY frame gets exactly one answer: an idle COMMAND (zero
throttle, hover tilt) before the flight, so the vehicle's link is fresh when
ARM arrives (the firmware arms only then), and in flight::

    TELEMETRY -> estimate (attitude, rates from telemetry; position, velocity
    from the position source) -> BalancePath target -> controller
    (ST3M: build_observation -> OnnxPolicy; or the PID) -> COMMAND

A frame that arrives corrupted (CRC or framing error) is answered by
repeating the last command, at most ``max_resends`` times in a row, so a
noisy downlink does not starve the vehicle; a silent one does, and the
vehicle fails safe on its own after 100 ms. No valid TELEMETRY for
``telemetry_timeout_s`` is reported, with the number of undecodable frames
(many: a wrong baud rate or port). A non-finite or out-of-range command is
never sent (the last good one is repeated, the controller reset; after 0.5 s
of bad output the ground station stops commanding, as in the ``coast`` phase:
the vehicle's failsafe holds, descends and disarms at touchdown).

Safety:

* The ground station commands only a vehicle it armed: one that is not
  DISARMED when it connects (in failsafe after its ground station was lost,
  or flown by another) gets nothing, not even the idle COMMAND, whose 200 ms
  would recover the failsafe to ARMED at zero throttle; :meth:`run` ends with
  a :class:`St3mError` saying so.
* ARM(0) cuts the motors, so it is sent in the air only on Ctrl-C (or
  :meth:`GroundStation.request_stop`): ARM(0) frames, then wait for DISARMED
  (0.5 s at most), then close. A failed controller and any unexpected error
  in flight stop the commands instead (on the gear: ARM(0)); an unexpected
  error then ends :meth:`run` with a :class:`St3mError` and its traceback in
  the flight log. A flight log that cannot be written is reported once and
  the flight goes on without it. Every exit writes the log's ``end`` record.
* A port that vanishes is reported and reopened every ``reconnect_period_s``
  until it is back (the vehicle meanwhile fails safe by itself); a vehicle
  found disarmed after that ends the flight.
"""

from __future__ import annotations

import math
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from st3m.control.interface import Controller
from st3m.control.land import LAND_HEIGHT_M
from st3m.control.st3m_controller import ST3MController
from st3m.errors import St3mError
from st3m.flight.crash import crash_codes
from st3m.flight.metrics import flight_metrics
from st3m.link.estimator import ATTITUDE_SOURCES, AidedAttitude, estimate, u32_diff_us
from st3m.link.log import LOG_VERSION, LogWriter, to_flight_log
from st3m.link.port import LinkPort, PortLost
from st3m.link.position import UdpPositionSource, check_position_source, open_position_source
from st3m.link.status import LoopStats, StatusLine
from st3m.planning.balancepath import BalanceConfig, BalancePlanner, config_for
from st3m.planning.trajectories import Trajectory
from st3m.protocol import Arm, Command, Decoder, ErrorKind, Status, Telemetry, encode
from st3m.sim.actions import ActionMap
from st3m.sim.params import VehicleParams
from st3m.sim.trim import hover_trim

__all__ = ["LinkConfig", "LinkResult", "GroundStation", "STATE_NAMES"]

STATE_NAMES = {0: "DISARMED", 1: "ARMED", 2: "FAILSAFE_HOLD", 3: "FAILSAFE_DESCEND"}
_FLAG_IMU_FAULT = 0x02
FINISH_RADIUS_M = 0.5
FINISH_SPEED_M_S = 0.5
_BAD_TICKS_MAX = 50  # 0.5 s of invalid controller output at 100 Hz: the controller has failed
_CATCH_UP_MAX = 100  # control periods (1 s) a lost-telemetry gap is caught up for; longer: controller reset
_GROUND_SPEED_M_S = 0.5  # on the gear (for ARM(0) instead of a failsafe): within the land band, slower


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
    position_stale_s: float = 0.5  # wall age of the newest sample
    position_stale_vehicle_us: int = 200_000  # or its lag behind telemetry on the vehicle clock
    arm_timeout_frames: int = 300  # give up arming after 3 s of telemetry
    tail_s: float = 15.0  # flight time after the planned path's end (as st3m eval)
    finish_hold_s: float = 1.0  # keep flying this long after the finish condition
    max_resends: int = 3
    status: bool = True
    balance: BalanceConfig | None = None  # default: BalancePath defaults with the controller's lead
    max_flight_s: float | None = None  # end (disarm) after this much flight time (benchmarks)
    attitude: str = "aided"  # or "onboard" (TELEMETRY quat); see st3m.link.estimator


@dataclass
class LinkResult:
    reason: str  # finished, interrupted, vehicle_disarmed, controller_failed, timeout, crashed, ...
    metrics: dict[str, Any] | None
    counters: dict[str, int]
    stats: dict[str, Any]
    log: Path | None
    events: list[str] = field(default_factory=list)
    stats_obj: LoopStats | None = None

    @property
    def ok(self) -> bool:
        return self.reason == "finished"


class _Stop(Exception):
    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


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
        self.traj = trajectory
        self.confirm = confirm
        self.status = status or StatusLine(enabled=config.status)
        self.amap = ActionMap.from_vehicle(vehicle)
        trim = hover_trim(vehicle)
        mu = float(np.mean(trim.mu))
        self.idle = Command((0.0, 0.0, 0.0), (mu, mu))
        bal = config.balance if config.balance is not None else config_for(controller)
        self.planner = BalancePlanner.plan(trajectory, bal)
        if config.attitude not in ATTITUDE_SOURCES:
            raise St3mError(f"attitude source must be one of {ATTITUDE_SOURCES}, got {config.attitude!r}")
        check_position_source(config.position_source)
        self.port = LinkPort(config.port, config.baudrate)
        self.decoder = Decoder()
        self.stats = LoopStats()
        self._stop = threading.Event()
        self._t0 = time.monotonic()
        self.events: list[str] = []
        self.log = LogWriter(config.log, self._t0, on_error=self._log_failed)
        self.seq = 0
        self.phase = "connect"
        self.vstate: int | None = None
        self.healthy = 0
        self.last_status: Status | None = None
        self.last_tel_wall = 0.0
        self.silent = 0  # reported: 0 nothing, 1 no telemetry, 2 no valid telemetry but undecodable frames
        self.bad_frames = 0  # CRC/framing errors since the last valid TELEMETRY
        self.t0_us: int | None = None
        self.last_cmd: Command | None = None
        self.resends = 0
        self.bad_ticks = 0
        self.arm_frames = 0
        self.finished_at: float | None = None
        self.end_reason = "finished"
        self.flight_t = 0.0
        self.ctrl_t: float | None = None  # flight time of the controller's last call
        self.pos_err = math.nan
        self.ticks: list[dict[str, Any]] = []
        self.last_tick_wall = -math.inf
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
        self._confirm_result: bool | None = None
        self._failsafe_reported = False
        self.pos_src: UdpPositionSource | None = None
        self.aided = AidedAttitude() if config.attitude == "aided" else None

    # ------------------------------------------------------------------ public
    def request_stop(self) -> None:
        """The programmatic Ctrl-C: disarm and close at the next loop iteration."""
        self._stop.set()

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
        try:
            try:
                self.pos_src = open_position_source(self.cfg.position_source)
                self._connect_first()
                reason = self._loop()
            except _Stop as s:
                reason = s.reason
            except KeyboardInterrupt:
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
            self.port.close()
            if self.pos_src is not None:
                self.pos_src.close()
            metrics = None
            if self.ticks:
                fl = to_flight_log([{"k": "meta", **meta}] + self.ticks)
                metrics = flight_metrics(fl)[0]
            self.log.write(
                "end",
                reason=reason,
                error=None if error is None else str(error),
                phase=self.phase,
                metrics=metrics,
                counters=self.counters,
                stats=self.stats.summary(),
            )
            self.log.close()
            self.status.close()
        if error is not None:
            raise error from bug
        return LinkResult(
            reason, metrics, dict(self.counters), self.stats.summary(), self.cfg.log, self.events, self.stats
        )

    def _leave(self, reason: str) -> str:
        """Leave the vehicle safe at the end of :meth:`run`; returns what was done, for the user.

        Arming, or already disarming (on the ground, a crash): ARM(0). Flying:
        ARM(0) on Ctrl-C, as documented, or when the vehicle rests on its gear;
        otherwise nothing more is sent and the vehicle's failsafe holds,
        descends and disarms at touchdown (ARM(0) would cut its motors in the
        air). Before arming the vehicle was DISARMED (or not ours), and after the
        flight it is: nothing.
        """
        phase = self.phase
        flying = phase in ("fly", "coast")
        if phase in ("arm", "disarm") or (flying and (reason == "interrupted" or self._on_ground())):
            self._disarm(reason)
            return "DISARM was sent"
        if flying:
            what = (
                "the ground station stopped commanding in the air; the vehicle fails safe on its own "
                "(hold, descend, disarm at touchdown)"
            )
            self._event("stopped_commanding", f"{reason}: {what}")
            return what
        return ""

    def _on_ground(self) -> bool:
        """Whether the newest control tick (at most 0.5 s old) saw the vehicle resting on its gear."""
        if not self.ticks or time.monotonic() - self.last_tick_wall > 0.5:
            return False
        r = self.ticks[-1]
        gear = self.vehicle.geometry.gear_height_m + LAND_HEIGHT_M
        return -r["pos"][2] <= gear and float(np.linalg.norm(r["vel"])) < _GROUND_SPEED_M_S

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
            f"unexpected error in the {self.phase} phase: {type(exc).__name__}: {exc}{where}. "
            + (f"{left[0].upper()}{left[1:]}. " if left else "")
            + f"This is a bug in st3m: please report it{log}"
        )

    # ------------------------------------------------------------------ helpers
    def _log_failed(self, msg: str) -> None:
        """The flight log's writer gave up (disk full, ...): say so once; the flight goes on."""
        self.events.append("log_failed")
        self.status.event(f"{msg}; the flight goes on")

    def _event(self, what: str, msg: str) -> None:
        self.events.append(what)
        self.log.write("event", what=what, msg=msg)
        self.log.flush()
        self.status.event(msg)

    def _send(self, msg, why: str | None = None) -> int:
        seq = self.seq
        self.seq = (self.seq + 1) & 0xFFFF
        self.port.write(encode(msg, seq))
        if isinstance(msg, Command):
            self.counters["commands_sent"] += 1
        if why is not None:
            vals = [*msg.throttle, *msg.tilt] if isinstance(msg, Command) else [msg.arm]
            self.log.write(
                "cmd", seq=seq, type="command" if isinstance(msg, Command) else "arm", values=vals, why=why
            )
        return seq

    def _connect_first(self) -> None:
        self.status.event(f"opening {self.cfg.port}")
        deadline = time.monotonic() + self.cfg.connect_timeout_s
        while not self.port.try_open():
            if self._stop.is_set():
                raise _Stop("interrupted")
            if time.monotonic() > deadline:
                raise St3mError(
                    f"cannot open {self.cfg.port}: {self.port.last_error}. Is the vehicle "
                    "(or `st3m sim-device`) running? Check the path or URL "
                    "(a pty, /dev/ttyACM0, /dev/rfcomm0, socket://HOST:PORT)"
                )
            time.sleep(self.cfg.reconnect_period_s)
        self.phase = "wait"
        self.last_tel_wall = time.monotonic()
        self._event("opened", f"{self.cfg.port} open; waiting for healthy telemetry")

    def _reconnect(self, err: str) -> None:
        self.counters["link_losses"] += 1
        self._event(
            "link_lost",
            f"LINK LOST ({err}); the vehicle fails safe on its own. "
            f"Reopening {self.cfg.port} every {self.cfg.reconnect_period_s:g} s ...",
        )
        tries = 0
        while not self.port.try_open():
            if self._stop.is_set():
                raise _Stop("interrupted")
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
            if self._stop.is_set():
                raise _Stop("interrupted")
            try:
                if port.wait_readable(0.05):
                    data = port.read()
                    if data:
                        t_rx = time.perf_counter()
                        t_a = time.perf_counter_ns()
                        events = self.decoder.feed_events(data)
                        decode_us = (time.perf_counter_ns() - t_a) / 1000 / max(1, len(events))
                        for ev in events:
                            done = self._on_event(ev, t_rx, decode_us)
                            if done is not None:
                                return done
                # also while bytes arrive: bytes that never make a valid frame are not telemetry
                self._idle_checks()
            except PortLost as exc:
                self._reconnect(str(exc))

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

    def _on_event(self, ev, t_rx: float, decode_us: float) -> str | None:
        if isinstance(ev, ErrorKind):
            self.bad_frames += 1
            if ev is ErrorKind.CRC:
                self.counters["rx_crc_errors"] += 1
            else:
                self.counters["rx_framing_errors"] += 1
            if self.phase == "fly" and self.last_cmd is not None and self.resends < self.cfg.max_resends:
                self.resends += 1
                self.counters["resends"] += 1
                self._send(self.last_cmd, "resend")
            return None
        msg = ev.message
        if isinstance(msg, Status):
            self.last_status = msg
            self.counters["status"] += 1
            self.log.write(
                "status",
                seq=ev.seq,
                t_us=msg.time_us,
                frames_ok=msg.frames_ok,
                crc_errors=msg.crc_errors,
                framing_errors=msg.framing_errors,
                rejected_commands=msg.rejected_commands,
                loop_overruns=msg.loop_overruns,
                battery_mv=msg.battery_mv,
            )
            return None
        if isinstance(msg, Telemetry):
            return self._on_telemetry(ev.seq, msg, t_rx, decode_us)
        return None  # an uplink message type echoed back: ignore

    def _on_telemetry(self, seq: int, tel: Telemetry, t_rx: float, decode_us: float) -> str | None:
        self.counters["telemetry"] += 1
        self.last_tel_wall = time.monotonic()
        self.bad_frames = 0
        if self.silent:
            self.silent = 0
            self._event("telemetry_back", "telemetry is back")
        self.stats.arrival(t_rx, tel.time_us)
        self.log.write(
            "tel",
            seq=seq,
            t_us=tel.time_us,
            acc=list(tel.accel),
            gyro=list(tel.gyro),
            quat=list(tel.quat),
            lcs=tel.last_cmd_seq,
            state=tel.state,
            flags=tel.flags,
        )
        prev_state, self.vstate = self.vstate, tel.state
        if prev_state is not None and prev_state != tel.state:
            self.log.write("event", what="vehicle_state", msg=STATE_NAMES.get(tel.state, str(tel.state)))
        self.resends = 0
        if self._stop.is_set():
            raise _Stop("interrupted")
        phase = self.phase
        out = None
        if phase == "fly":
            out = self._fly(seq, tel, t_rx, decode_us)
        elif phase in ("wait", "confirm", "arm"):
            self._pre_flight(tel)
            if self.phase == "fly":  # the first ARMED frame is flight time 0, as in st3m eval
                out = self._fly(seq, tel, t_rx, decode_us)
            else:
                self._send(self.idle, "idle")
        elif phase == "disarm":
            self._send(Arm(0), "disarm")
            if tel.state == 0:
                self._event("disarmed", "vehicle DISARMED")
                self.phase, out = "done", self.end_reason
        elif phase == "coast":
            # an air-ending trajectory: no more commands; the vehicle's failsafe lands and disarms it
            if tel.state == 0:
                self._event("landed", "vehicle landed and DISARMED itself (failsafe descent)")
                self.phase, out = "done", self.end_reason
        if self.status.due():
            self._show()
        return out

    def _position(self, tel: Telemetry):
        src = self.pos_src
        s = src.poll() if src is not None else None
        if s is None:
            return None
        if src.age_s() > self.cfg.position_stale_s:
            return None
        if s.vehicle_clock and s.t_us is not None:
            if abs(u32_diff_us(tel.time_us, s.t_us)) > self.cfg.position_stale_vehicle_us:
                return None
        return s

    def _pre_flight(self, tel: Telemetry) -> None:
        if self.phase in ("wait", "confirm") and tel.state != 0:
            # not ours: answering with the idle COMMAND would recover a failsafe to ARMED at zero throttle
            state = STATE_NAMES.get(tel.state, f"in state {tel.state}")
            raise St3mError(
                f"the vehicle on {self.cfg.port} is {state}, not DISARMED: st3m link will not take over a "
                "vehicle it did not arm, and sent it nothing. If its ground station was lost, its failsafe "
                "holds, descends and disarms at touchdown (firmware/README.md, 'States and transitions'); "
                "start st3m link again once it is DISARMED. If another ground station flies it, leave it be"
            )
        q = np.array(tel.quat)
        ok = (tel.flags & _FLAG_IMU_FAULT) == 0 and np.isfinite(q).all() and abs(float(q @ q) - 1.0) < 0.05
        pos_ok = self._position(tel) is not None
        if self.phase == "wait":
            self.healthy = self.healthy + 1 if (ok and pos_ok) else 0
            if self.healthy >= self.cfg.healthy_frames:
                self._event("healthy", f"telemetry healthy ({self.healthy} frames), position source fresh")
                self.phase = "confirm"
                if self.cfg.yes or self.confirm is None:
                    self._confirm_result = True
                else:
                    threading.Thread(target=self._ask, daemon=True).start()
            elif self.status.due():
                why = (
                    "IMU fault or bad attitude"
                    if not ok
                    else (f"no fresh position sample from {self.cfg.position_source}" if not pos_ok else "")
                )
                self.status.show(f"WAIT healthy telemetry {self.healthy}/{self.cfg.healthy_frames} {why}")
        if self.phase == "confirm":
            if self._confirm_result is None:
                return
            if not self._confirm_result:
                raise _Stop("declined")
            if not (ok and pos_ok):
                self.phase, self.healthy, self._confirm_result = "wait", 0, None
                self._event(
                    "unhealthy", "telemetry or position became unhealthy before arming; waiting again"
                )
                return
            self.phase = "arm"
            self.arm_frames = 0
            self._event("arming", "arming")
        if self.phase == "arm":
            if tel.state == 1:
                self.phase = "fly"
                self.t0_us = tel.time_us
                self.controller.reset(1)
                self.ctrl_t = None
                self.planner.reset()
                if self.aided is not None:
                    self.aided.reset()
                self._event(
                    "armed", f"ARMED; flying {self.traj.name} with {getattr(self.controller, 'name', '')}"
                )
                return
            if self.arm_frames % 10 == 0:
                self._send(Arm(1), "arm")
            self.arm_frames += 1
            if self.arm_frames > self.cfg.arm_timeout_frames:
                raise St3mError(
                    "the vehicle refused to arm for 3 s (it arms only with a healthy IMU, "
                    "a fresh idle COMMAND and from DISARMED; "
                    "see firmware/README.md, 'States and transitions')"
                )

    def _ask(self) -> None:
        try:
            self._confirm_result = bool(self.confirm())
        except Exception:
            self._confirm_result = False

    # ------------------------------------------------------------------ flight
    def _fly(self, seq: int, tel: Telemetry, t_rx: float, decode_us: float) -> str | None:
        t_a = time.perf_counter_ns()
        if tel.state == 0:
            self._event(
                "vehicle_disarmed",
                "the vehicle is DISARMED (failsafe descent ended, or disarmed on board); flight over",
            )
            self.phase = "done"
            return "vehicle_disarmed"
        if tel.state in (2, 3):
            if not self._failsafe_reported:
                self._failsafe_reported = True
                self._event(
                    "failsafe",
                    f"vehicle in {STATE_NAMES[tel.state]}; commanding on (it recovers after "
                    "200 ms of fresh commands)",
                )
        else:
            self._failsafe_reported = False
        t = u32_diff_us(tel.time_us, self.t0_us) * 1e-6
        self.flight_t = t
        sample = self._position(tel)
        est = estimate(tel, sample, self.aided) if sample is not None else None
        t_b = time.perf_counter_ns()
        if est is None:
            self.counters["stale_position"] += 1
            if self.counters["stale_position"] % 50 == 1:
                self._event("stale_position", "no fresh position sample (or bad attitude): not commanding")
            return None
        self._catch_up(t, est.state)
        tgt, done = self.planner.target(t, est.state.pos[0])
        cmd = np.asarray(self.controller.command(est.state, tgt[None, :]), dtype=np.float64).reshape(-1)
        self.ctrl_t = t
        t_c = time.perf_counter_ns()
        good = cmd.size == 5 and np.isfinite(cmd).all()
        if good:
            lo, hi = self.amap.command_low, self.amap.command_high
            if ((cmd < lo - 1e-6) | (cmd > hi + 1e-6)).any():
                good = False
        if good:
            cmd = np.clip(cmd, self.amap.command_low, self.amap.command_high)
            msg = Command((float(cmd[0]), float(cmd[1]), float(cmd[2])), (float(cmd[3]), float(cmd[4])))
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
            if self.bad_ticks > _BAD_TICKS_MAX:
                self._controller_failed(t)
                return None
            msg = self.last_cmd or self.idle
        cmd_seq = self._send(msg)
        self.last_cmd = msg
        t_d = time.perf_counter_ns()
        self.stats.tick(decode_us, (t_b - t_a) / 1000, (t_c - t_b) / 1000, (t_d - t_c) / 1000)
        p = est.state.pos[0]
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
            "target": tgt.tolist(),
            "ref": ref.tolist(),
            "done": bool(done),
            "cmd_seq": cmd_seq,
            "cmd": [*msg.throttle, *msg.tilt],
            "state": tel.state,
            "us": [
                round(decode_us, 1),
                round((t_b - t_a) / 1000, 1),
                round((t_c - t_b) / 1000, 1),
                round((t_d - t_c) / 1000, 1),
            ],
        }
        self.ticks.append(rec)
        self.last_tick_wall = time.monotonic()
        self.log.write("tick", **{k: v for k, v in rec.items() if k != "k"})
        # a crash as st3m eval judges one: inverted, or hitting the ground faster than 2 m/s
        gear = self.vehicle.geometry.gear_height_m
        if crash_codes(p, est.vel_ned, est.rotmat[2, 2], gear) > 0:
            self.end_reason = "crashed"
            self.phase = "disarm"
            self._send(Arm(0), "disarm")
            self._event("crashed", f"CRASH at t = {t:.2f} s (inverted or hard ground impact): disarming")
            return None
        # end of the flight
        end = self.traj.end
        if done and self.finished_at is None:
            if np.linalg.norm(p - end) <= FINISH_RADIUS_M and np.linalg.norm(est.vel_ned) <= FINISH_SPEED_M_S:
                self.finished_at = t
                self._event("finished", f"trajectory finished at t = {t:.2f} s")
        over = self.finished_at is not None and t >= self.finished_at + self.cfg.finish_hold_s
        if self.cfg.max_flight_s is not None and t >= self.cfg.max_flight_s:
            self.end_reason = "time_limit"
            self.phase = "disarm"
            self._send(Arm(0), "disarm")
            self._event("time_limit", f"flight time limit {self.cfg.max_flight_s:g} s reached: disarming")
            return None
        timeout = t >= self.planner.L.duration + self.cfg.tail_s
        if over or timeout:
            if timeout and self.finished_at is None:
                self.end_reason = "timeout"
                self._event(
                    "timeout", f"the vehicle did not finish within {self.cfg.tail_s:g} s after the plan"
                )
            on_ground = -float(end[2]) < 0.5
            if on_ground:
                self.phase = "disarm"
                self._send(Arm(0), "disarm")
                self._event("disarming", "on the ground at the end: disarming")
            else:
                self.phase = "coast"
                self._event(
                    "coast",
                    "trajectory ends in the air: no more commands; the vehicle's failsafe "
                    "holds, descends and disarms at touchdown",
                )
        return None

    def _catch_up(self, t: float, state: Any) -> None:
        """Call the controller for the control periods lost TELEMETRY frames skipped since its last call.

        The controllers are discrete-time at their period ``dt`` (10 ms): each call advances their
        integrators and differences the targets over one period. A lost frame would otherwise make the
        next call see two periods of target motion as one: at 12 m/s, a 24 m/s target velocity kick.
        The skipped periods are therefore run with the newest estimate and the targets of their own
        times, their commands discarded. A gap over ``_CATCH_UP_MAX`` periods (1 s: the vehicle's
        failsafe has held it for most of that) resets the controller instead. (A 0.1 s limit reset the
        PID mid-cruise, its feed-forward with it, whenever a loaded machine delayed a few frames.)
        """
        dt = float(getattr(self.controller, "dt", 0.01))
        if self.ctrl_t is None or not dt > 0:
            return
        missed = int(round((t - self.ctrl_t) / dt)) - 1
        if missed <= 0:
            return
        if missed > _CATCH_UP_MAX:
            self.controller.reset(1)
            return
        self.counters["caught_up_ticks"] += missed
        for j in range(1, missed + 1):
            tgt, _ = self.planner.target(self.ctrl_t + j * dt, state.pos[0])
            self.controller.command(state, tgt[None, :])

    def _controller_failed(self, t: float) -> None:
        """0.5 s without a valid command: stop commanding (the failsafe lands it), or disarm on the gear."""
        self.end_reason = "controller_failed"
        what = f"the controller gave no valid command for {_BAD_TICKS_MAX / 100:g} s (t = {t:.2f} s)"
        if self._on_ground():
            self.phase = "disarm"
            self._send(Arm(0), "disarm")
            self._event("controller_failed", f"{what}; on the ground: disarming")
        else:
            self.phase = "coast"
            self._event(
                "controller_failed",
                f"{what}: no more commands; the vehicle's failsafe holds, descends and disarms at touchdown",
            )

    def _disarm(self, reason: str) -> None:
        """Send ARM(0) frames and wait (0.5 s at most) for DISARMED."""
        if not self.port.is_open:
            self._event(
                "disarm_failed", "cannot send DISARM: the port is gone (the vehicle fails safe on its own)"
            )
            return
        try:
            for _ in range(3):
                self._send(Arm(0), "disarm")
            deadline = time.monotonic() + 0.5
            while time.monotonic() < deadline:
                if not self.port.wait_readable(0.02):
                    continue
                for ev in self.decoder.feed(self.port.read()):
                    if isinstance(ev.message, Telemetry):
                        self.vstate = ev.message.state
                        if ev.message.state == 0:
                            self._event("disarmed", f"{reason}: DISARM sent, vehicle DISARMED")
                            return
                        self._send(Arm(0), "disarm")
            self._event("disarm_unconfirmed", f"{reason}: DISARM sent, no DISARMED telemetry within 0.5 s")
        except PortLost as exc:
            self._event("disarm_failed", f"port lost while disarming: {exc}")

    # ------------------------------------------------------------------ status
    def _show(self) -> None:
        st = self.last_status
        dev = (
            f"vehicle {st.frames_ok} ok {st.crc_errors} crc {st.framing_errors} frm "
            f"{st.rejected_commands} rej"
            if st
            else "vehicle: no STATUS yet"
        )
        c = self.counters
        vs = STATE_NAMES.get(self.vstate, "?") if self.vstate is not None else "?"
        txt = (
            f"{self.phase.upper()} t={self.flight_t:6.2f}s {vs} | loop {self.stats.rate_hz:6.1f} Hz "
            f"jitter p99 {self.stats.recent_jitter_p99_ms():.2f} ms | rx {c['telemetry']} tel "
            f"{c['rx_crc_errors']} crc {c['rx_framing_errors']} frm | {dev} | pos err "
            f"{self.pos_err:.2f} m | {getattr(self.controller, 'name', '')}"
        )
        self.status.show(txt)
