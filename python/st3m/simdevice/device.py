"""The sim-device: the firmware core behind a serial port, flying in the simulator.

One loop, in simulation time, one firmware tick (1 ms, as the Teensy's loop)
after another. At tick ``t`` (us):

1. a cut starts or ends (the ports close, or come back: a new pty, the same
   symlink and TCP port);
2. bytes from the ports enter the uplink channel (impairments, latency) and
   the bytes due are fed to the firmware (``FirmwareCore.feed``);
3. the IMU sample at ``t`` (:meth:`SimWorld.imu_sample`) goes to ``FirmwareCore.imu``;
4. ``FirmwareCore.update(t)`` gives the outputs; its TELEMETRY/STATUS bytes go
   through the downlink channel to the ports, preceded by the side channel's
   position sample when a TELEMETRY frame is among them;
5. the physics advances to ``t + 1 ms`` holding the new outputs (throttle, tilt).

Start: the vehicle is powered on DISARMED, at rest on the ground (gear down,
motors stopped) *below* the start point it is given, whatever that point's
height: a trajectory that begins in the air (``--trajectory steps`` starts
10 m up) does not drop a disarmed vehicle from there before a ground station
connects. The ground station takes off from the ground below the start
(:func:`ground_start`; the ``placed`` event of the truth log records both).

Authentication: with ``DeviceConfig.key`` the device acts as provisioned
with that key (SPEC.md section 8): it draws its boot session S from the OS's
random source (``DeviceConfig.session`` fixes it, for tests), signs its
TELEMETRY and STATUS, and applies only COMMAND and ARM frames that verify,
carry S and a fresh counter. Without a key it speaks protocol v1.

USB: ``usb`` is a second port, the vehicle's USB serial (a pty): its bytes
go to the firmware's USB parser (``PORT_USB``) with no impairment and no
cut, and the answers to setup and key frames (KEY_INFO, PARAM_VALUE,
SETUP_ACK) go back on it only. The parameters are stored in
``DeviceConfig.eeprom`` (a file; memory when None): loaded at power-on
(``st3m.firmware.setup.load_params``, a bad image gives the defaults and says
so in every answer) and written on PARAM_SAVE.

Clients: see :mod:`st3m.simdevice.transport` (one TCP client is the link at
a time, the first to connect; the others are closed at once). Clients that
connect and leave in any order never stop the device: the port descriptors
are asked for anew before every wait.

The world's 400 Hz substeps start 1 ms after the firmware's clock, so the
TELEMETRY instants (every 10 ms from power-on) fall 1 ms before a substep
boundary: a COMMAND answering a TELEMETRY is fed at the next tick and holds
over exactly four substeps, as in ``st3m eval`` with a 1 ms latency.

Pacing: simulation time runs ``speed`` times faster than the wall clock
(``speed = inf``: no pacing). With ``lockstep`` the device, after each
TELEMETRY frame that left intact (not dropped, no byte corrupted, the link
not cut: the ground station will answer it), waits (wall clock, up to
``lockstep_timeout_s``) until the ground station's next frame has arrived,
so an accelerated flight is as deterministic as the ground station and does
not depend on how fast the machine is. A wait that times out disengages the
lockstep until the ground station sends again; while disengaged an unpaced
device runs at real time.
"""

from __future__ import annotations

import json
import math
import secrets
import select
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from st3m.errors import St3mError
from st3m.firmware.core import ONBOARD_CONTROLLERS, PORT_USB, FirmwareCore, config_from_vehicle
from st3m.firmware.pid import config_struct as pid_config_struct
from st3m.firmware.setup import CoreSetup, Eeprom, load_params
from st3m.protocol import Decoder, Telemetry, frame_len
from st3m.protocol.auth import tag_verifies
from st3m.protocol.messages import MessageType, VehicleState
from st3m.sim.params import VehicleParams
from st3m.sim.trim import hover_trim
from st3m.simdevice.altsensors import SimAltSensors
from st3m.simdevice.impair import Channel, Impairments
from st3m.simdevice.sidechannel import SideChannel
from st3m.simdevice.transport import Port
from st3m.simdevice.world import SimWorld

__all__ = ["DeviceConfig", "SimDevice", "STATE_NAMES", "ground_start"]

STATE_NAMES = {int(s): s.name for s in VehicleState}  # the truth log's spelling of the protocol's states
_TEL_LEN = frame_len(MessageType.TELEMETRY)  # 59 bytes on the wire (75 authenticated)
_PHASE_US = 1000  # physics clock offset after the firmware's (see the module docstring)
_SLIP_S = 0.05  # pacing: a wall-clock backlog larger than this is dropped, not caught up


def ground_start(start: tuple[float, float, float] | np.ndarray) -> tuple[float, float, float]:
    """The point on the ground (NED, z = 0) below ``start`` (3,), m: where the device powers on."""
    x, y, z = (float(v) for v in start)
    if not all(math.isfinite(v) for v in (x, y, z)):
        raise St3mError(f"the start position must be finite (m, NED), got {tuple(start)!r}")
    return (x, y, 0.0)


@dataclass(frozen=True)
class DeviceConfig:
    """How the sim-device runs (times in the names' units)."""

    speed: float = 1.0  # simulation seconds per wall second; math.inf = unpaced
    lockstep: bool = False
    lockstep_timeout_s: float = 0.5
    tick_us: int = 1000  # firmware loop period (the Teensy's 1 kHz)
    duration_s: float | None = None  # stop after this much simulation time
    impairments: Impairments = field(default_factory=Impairments)
    seed: int = 0
    imu_noise: bool = True
    truth_log_period_us: int = 10_000
    randomize: bool = False  # the world's airframe and wind from the training randomisation (SimWorld)
    key: bytes | None = None  # the link key (32 bytes): the device acts as provisioned with it
    session: int | None = None  # boot session S (non-zero u32); None: drawn from the OS's random source
    eeprom: Path | None = None  # the stored parameter image (a file); None: in memory, lost at exit
    policy: bool = True  # the core built with the shipped policy: it can fly the on-board mode (NAV_UPLINK)
    baro: bool = False  # a BMP388-class barometer fitted (st3m.simdevice.altsensors; ALT_SENSORS down)
    rangefinder: bool = False  # a VL53L1X-class downward range finder fitted
    # which controller flies on board (the parameter onboard_controller; st3m.firmware.core
    # ONBOARD_CONTROLLERS); None: the stored parameter (st3m by default)
    onboard_controller: str | None = None

    def __post_init__(self) -> None:
        if self.key is not None and len(self.key) != 32:
            raise St3mError("a link key is 32 bytes; make one with `st3m key new --out FILE`")
        if self.session is not None and not 0 < self.session <= 0xFFFFFFFF:
            raise St3mError(f"--session takes a non-zero u32, got {self.session}")
        if not (self.speed > 0):
            raise St3mError(f"--speed must be > 0 (or 'max'), got {self.speed}")
        if self.lockstep_timeout_s <= 0:
            raise St3mError("the lockstep timeout must be > 0 s")
        oc = self.onboard_controller
        if oc is not None and oc not in ONBOARD_CONTROLLERS:
            raise St3mError(f"--onboard-controller is one of {', '.join(ONBOARD_CONTROLLERS)}, got {oc!r}")


class SimDevice:
    """The firmware core, its world and its ports. :meth:`run` until stopped."""

    def __init__(
        self,
        vehicle: VehicleParams,
        config: DeviceConfig,
        ports: list[Port],
        side_channel: SideChannel | None = None,
        truth_log: str | Path | None = None,
        start: tuple[float, float, float] = (0.0, 0.0, 0.0),
        announce: Callable[[str], None] | None = None,
        usb: Port | None = None,
    ) -> None:
        self.vehicle = vehicle
        self.cfg = config
        self.ports = ports
        self.side = side_channel
        self.announce = announce or (lambda msg: None)
        trim = hover_trim(vehicle)
        fw_cfg = config_from_vehicle(vehicle, float(np.mean(trim.throttle)), float(np.mean(trim.mu)))
        self.eeprom = Eeprom(config.eeprom)
        self.params_loaded = load_params(self.eeprom.read(), fw_cfg)
        fw_cfg = self.params_loaded.config
        if config.onboard_controller is not None:
            fw_cfg.onboard_controller = ONBOARD_CONTROLLERS[config.onboard_controller]
        self.core = FirmwareCore(fw_cfg, 0, policy=config.policy)
        if fw_cfg.onboard_controller == ONBOARD_CONTROLLERS["pid"]:
            self.core.set_pid_config(pid_config_struct(vehicle))  # the nominal vehicle, as a Teensy build
        self.setup = CoreSetup(self.core, self.params_loaded, self.eeprom)
        self.usb = usb
        self._usb_rx = bytearray()
        self.session = config.session if config.session is not None else secrets.randbelow(0xFFFFFFFF) + 1
        self.core.auth_begin(self.session, config.key)
        self._tel_len = frame_len(MessageType.TELEMETRY, auth=config.key is not None)
        self.start_requested = tuple(float(v) for v in start)
        self.start = ground_start(start)
        self.world = SimWorld(vehicle, self.start, True, seed=config.seed, imu_noise=config.imu_noise,
                              randomize=config.randomize)  # fmt: skip
        self.world.t_us = self.world._t_prev = _PHASE_US
        self.alt = SimAltSensors(config.baro, config.rangefinder, config.seed)
        self.core.alt_present(config.baro, config.rangefinder)
        rng = np.random.default_rng(config.seed + 1)
        self.up = Channel(config.impairments, rng)
        self.down = Channel(config.impairments, rng)
        self.t_us = 0
        self.state = VehicleState.DISARMED
        self.outputs = (0.0, 0.0, 0.0, fw_cfg.hover_tilt_rad, fw_cfg.hover_tilt_rad)
        self.cut = False
        self.last_rx_us: int | None = None  # last tick that fed link bytes to the firmware
        self.engaged = config.lockstep
        self.lockstep_waits = 0
        self.lockstep_timeouts = 0
        self._await: deque[int] = deque()
        self._own = Decoder()  # reads the device's own TELEMETRY (before impairment) for the truth log
        self._lock_dec: dict[int, Decoder] = {}  # per port: the frames that release the lockstep
        self._lock_counter = 0  # the newest counter of a frame that released it (replays never do)
        self._last_tel: Telemetry | None = None
        self._log: TextIO | None = None
        self._log_path = Path(truth_log) if truth_log else None
        self._last_flush = time.monotonic()
        self.events: list[dict[str, Any]] = []
        if self._log_path is not None:
            self._log_path.parent.mkdir(parents=True, exist_ok=True)
            self._log = self._log_path.open("w", buffering=1 << 16)

    # ------------------------------------------------------------------ log
    def _write(self, rec: dict[str, Any]) -> None:
        if self._log is not None:
            self._log.write(json.dumps(rec, separators=(",", ":")) + "\n")
            now = time.monotonic()
            if now - self._last_flush >= 0.5:
                self._log.flush()
                self._last_flush = now

    def _event(self, what: str, **kw: Any) -> None:
        rec = {"k": "event", "t_us": self.t_us, "what": what, **kw}
        self.events.append(rec)
        self._write(rec)
        if self._log is not None:
            self._log.flush()

    # ------------------------------------------------------------------ ports
    def _fds(self) -> list[int]:
        usb = self.usb.filenos() if self.usb is not None else []
        return [fd for p in self.ports for fd in p.filenos()] + usb

    def _read_ports(self, t_us: int) -> bool:
        """Read every port into the uplink; True if a frame delimiter arrived.

        With a key, only a frame that verifies with it for this session, with a
        counter newer than any before, counts as the ground station's answer
        (the lockstep's release): a second sender's bytes, replays included,
        do not make the device run ahead of the station.
        """
        got_delim = False
        if self.usb is not None:
            self._usb_rx += self.usb.read()  # fed at the next tick; not a ground-station answer
        for i, p in enumerate(self.ports):
            data = p.read()
            if data:
                if 0 in data:
                    got_delim = got_delim or self._answers(i, data)
                self.up.push(data, t_us)
        if got_delim and not self.engaged and self.cfg.lockstep:
            self.engaged = True
        return got_delim

    def _answers(self, port: int, data: bytes) -> bool:
        """Whether ``data`` (with a 0x00) from port ``port`` completes the ground station's frame."""
        if self.cfg.key is None:
            return True
        dec = self._lock_dec.setdefault(port, Decoder())
        fresh = False
        for d in dec.feed(data):
            if d.auth is None or d.auth.session != self.session or not tag_verifies(self.cfg.key, d):
                continue
            if d.auth.counter > self._lock_counter:  # a replayed frame (an old counter) is no answer
                self._lock_counter = d.auth.counter
                fresh = True
        return fresh

    def _write_ports(self, data: bytes) -> None:
        if data:
            for p in self.ports:
                p.write(data)

    # ------------------------------------------------------------------ one tick
    def tick(self, t_us: int) -> bool:
        """Run firmware tick ``t_us``; True if a TELEMETRY frame reached the ports intact enough to answer."""
        self.t_us = t_us
        imp = self.cfg.impairments
        cut = imp.cut(t_us)
        if cut != self.cut:
            self.cut = cut
            if cut:
                for p in self.ports:
                    p.close()
                self.up.clear()
                self.down.clear()
                self._await.clear()
                self._event("cut_start")
                self.announce(f"link cut at t = {t_us / 1e6:.3f} s (ports closed)")
            else:
                for p in self.ports:
                    p.reopen()
                self._event("cut_end", ports={p.kind: p.url for p in self.ports})
                where = ", ".join(f"{p.kind} {p.url}" for p in self.ports)
                self.announce(f"link back at t = {t_us / 1e6:.3f} s: {where}")
        if not cut:
            self._read_ports(t_us)
        core = self.core
        if self.usb is not None and self._usb_rx:
            core.feed(bytes(self._usb_rx), t_us, PORT_USB)
            self._usb_rx.clear()
        rx = self.up.pop_due(t_us)
        if rx:
            core.feed(rx, t_us)
            self.last_rx_us = t_us
        acc, gyr = self.world.imu_sample(t_us)
        core.imu(acc, gyr, t_us)
        if any(self.alt.fitted):
            x = self.world.state[0]
            self.alt.step(t_us, float(x[2]), x[6:10], float(np.mean(self.outputs[:3])), core)
        out = core.update(t_us)
        self.outputs = (*out.throttle, *out.tilt)
        if out.state != self.state:
            new = STATE_NAMES.get(out.state, str(out.state))
            old = STATE_NAMES.get(self.state, str(self.state))
            self._event("state", state=new, previous=old, last_rx_us=self.last_rx_us)
            self.state = out.state
        answer = False
        usb_tx = core.read_usb_tx()
        if usb_tx and self.usb is not None:
            self.usb.write(usb_tx)
        tx = core.read_tx()
        if tx:
            has_tel = False
            for d in self._own.feed(tx):
                if isinstance(d.message, Telemetry):
                    self._last_tel = d.message
                    has_tel = True
            if has_tel:
                if self.side is not None and not cut:
                    p, v = self.world.position_velocity()
                    self.side.publish(self.world.t_us, p, v)
                self._truth(out)
            if not cut:
                for fate in self.down.push(tx, t_us):
                    if fate.length == self._tel_len and not fate.dropped and fate.corrupted == 0:
                        self._await.append(fate.due_us)
        if not cut:
            self._write_ports(self.down.pop_due(t_us))
            while self._await and self._await[0] <= t_us:
                self._await.popleft()
                answer = True
        self.world.advance(t_us + self.cfg.tick_us, self.outputs)
        return answer

    def _truth(self, out) -> None:
        tel = self._last_tel
        rec = {
            "k": "tel",
            "t_us": self.t_us,
            "t_phys_us": self.world.t_us,
            "state": out.state,
            "flags": out.flags,
            "last_cmd_seq": tel.last_cmd_seq if tel is not None else None,
            "applied": [float(x) for x in self.outputs],
            **self.world.truth(),
        }
        self._write(rec)

    # ------------------------------------------------------------------ lockstep
    def _lockstep_wait(self) -> None:
        """Wait (wall clock) until the ground station's next frame has arrived, or time out."""
        self.lockstep_waits += 1
        deadline = time.perf_counter() + self.cfg.lockstep_timeout_s
        while True:
            if self._read_ports(self.t_us):
                return
            left = deadline - time.perf_counter()
            if left <= 0:
                self.lockstep_timeouts += 1
                self.engaged = False
                return
            self._wait_readable(left)

    def _wait_readable(self, seconds: float) -> bool:
        """Wait up to ``seconds`` (wall) until a port has something to read; True if one has.

        The descriptors are asked for anew at every call: a TCP client that left
        (or was refused) since the last call has closed its socket, and a stale
        descriptor in ``select`` fails with EBADF.
        """
        fds = (self.usb.filenos() if self.usb is not None else []) if self.cut else self._fds()
        if not fds:
            time.sleep(min(seconds, 0.01))
            return False
        try:
            r, _, _ = select.select(fds, [], [], seconds)
        except (OSError, ValueError):  # a descriptor closed under us: ask again next time
            return False
        return bool(r)

    def _idle(self, seconds: float) -> None:
        """Sleep ``seconds`` of wall time, reading the ports as bytes arrive."""
        end = time.perf_counter() + seconds
        while True:
            left = end - time.perf_counter()
            if left <= 0:
                return
            if self._wait_readable(left):
                self._read_ports(self.t_us)

    # ------------------------------------------------------------------ run
    def run(self, stop: threading.Event | None = None) -> dict[str, Any]:
        """Run until ``stop`` is set or ``duration_s`` of simulation time has passed; returns the summary."""
        cfg = self.cfg
        tick = cfg.tick_us
        end_us = None if cfg.duration_s is None else int(round(cfg.duration_s * 1e6))
        t = self.t_us
        w0 = time.perf_counter()
        t_base = t
        self._event("start", speed=cfg.speed if math.isfinite(cfg.speed) else "max", lockstep=cfg.lockstep)
        self._event("placed", requested=list(self.start_requested), pos=list(self.start), on_ground=True)
        try:
            while stop is None or not stop.is_set():
                t += tick
                if end_us is not None and t > end_us:
                    break
                answer = self.tick(t)
                if answer and cfg.lockstep and self.engaged:
                    self._lockstep_wait()
                speed = cfg.speed
                if not math.isfinite(speed) and cfg.lockstep and not self.engaged:
                    speed = 1.0  # nobody answering: an unpaced lockstep device idles at real time
                if not math.isfinite(speed):
                    w0, t_base = time.perf_counter(), t
                    continue
                target = w0 + (t - t_base) * 1e-6 / speed
                now = time.perf_counter()
                if target > now:
                    self._idle(target - now)
                elif now - target > _SLIP_S:
                    w0, t_base = now, t
        finally:
            summary = self.summary()
            self._write({"k": "summary", **summary})
            self.close()
        return summary

    def summary(self) -> dict[str, Any]:
        c = self.core.counters()
        return {
            "t_us": self.t_us,
            "state": STATE_NAMES.get(self.state, str(self.state)),
            "firmware": {
                "frames_ok": c.frames_ok,
                "crc_errors": c.crc_errors,
                "framing_errors": c.framing_errors,
                "rejected_commands": c.rejected_commands,
                "commands_ok": c.commands_ok,
                "arms_refused": c.arms_refused,
                "telemetry_sent": c.telemetry_sent,
                "tx_dropped": c.tx_dropped,
                "auth_rejected": c.auth_rejected,
                "auth_unauthenticated": c.auth_unauthenticated,
                "auth_bad_tag": c.auth_bad_tag,
                "auth_session": c.auth_session,
                "auth_replay": c.auth_replay,
                "auth_no_key": c.auth_no_key,
            },
            "authenticated": self.cfg.key is not None,
            "session": self.session,
            "uplink": self.up.counters(),
            "downlink": self.down.counters(),
            "port_dropped_bytes": sum(p.dropped_bytes for p in self.ports),
            "side_channel_sent": self.side.sent if self.side is not None else 0,
            "lockstep_waits": self.lockstep_waits,
            "lockstep_timeouts": self.lockstep_timeouts,
        }

    def close(self) -> None:
        for p in self.ports:
            p.close()
        if self.usb is not None:
            self.usb.close()
        if self.side is not None:
            self.side.close()
        if self._log is not None:
            self._log.flush()
            self._log.close()
            self._log = None
