"""Setting up a vehicle over USB: its parameters and its bench outputs (``protocol/SPEC.md`` section 9).

:class:`SetupClient` speaks the setup messages on the vehicle's USB serial
port: PARAM_GET / PARAM_SET / PARAM_SAVE answered with PARAM_VALUE or
SETUP_ACK, and OUTPUT_TEST (the motor test, the ESC range calibration, the
servo travel). Every request is resent until its answer arrives (they are
idempotent), and each refusal becomes a one-line :class:`St3mError` that says
what to do. The vehicle takes none of this on the radio port or while armed.

:func:`read_param_file` / :func:`write_param_file` keep parameters in a TOML
file (a ``[params]`` table of ``name = value``); :func:`apply_params` writes
a whole set in an order the vehicle accepts, and restores the old values if
it cannot, so a bad file loses nothing.
"""

from __future__ import annotations

import math
import time
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Protocol

from st3m.errors import St3mError
from st3m.protocol import Decoder, encode
from st3m.protocol.messages import (
    OUTPUT_TEST_MAX_MS,
    OutputTest,
    ParamGet,
    ParamSave,
    ParamSet,
    ParamValue,
    SetupAck,
    SetupResult,
)

__all__ = [
    "LOAD_STATUS_TEXT",
    "SetupClient",
    "apply_params",
    "read_param_file",
    "write_param_file",
    "esc_mask",
    "servo_mask",
]

LOAD_STATUS_TEXT = {
    0: "ok",
    1: "blank (never saved): the vehicle runs on its compiled defaults",
    2: "not a parameter image (bad magic): the vehicle runs on its compiled defaults",
    3: "written by another firmware version: the vehicle runs on its compiled defaults",
    4: "bad length: the vehicle runs on its compiled defaults",
    5: "corrupt (bad CRC): the vehicle runs on its compiled defaults",
    6: "out of range: the vehicle runs on its compiled defaults",
}
"""What PARAM_VALUE / SETUP_ACK ``load_status`` means, for the operator."""


class _Port(Protocol):
    def write(self, data: bytes) -> None: ...
    def read(self) -> bytes: ...
    def wait_readable(self, timeout: float) -> bool: ...


def esc_mask(motor: int | None) -> int:
    """OUTPUT_TEST mask of ESC ``motor`` (1..3), or of all three for None."""
    if motor is None:
        return 0x07
    if motor not in (1, 2, 3):
        raise St3mError(f"--motor takes 1, 2 or 3, got {motor}")
    return 1 << (motor - 1)


def servo_mask(servo: int) -> int:
    """OUTPUT_TEST mask of tilt servo ``servo`` (1..2)."""
    if servo not in (1, 2):
        raise St3mError(f"a tilt servo is 1 or 2, got {servo}")
    return 1 << (servo + 2)


class SetupClient:
    """The setup messages on ``port`` (the vehicle's USB serial port).

    Args:
        port: a :class:`~st3m.link.port.LinkPort` (or anything with write, read, wait_readable).
        timeout_s: how long to wait for each answer (wall clock), s.
        resend_s: resend a request after this long without its answer, s.
        where: named in errors (e.g. " on /dev/ttyACM0").
    """

    def __init__(self, port: _Port, timeout_s: float = 2.0, resend_s: float = 0.25, where: str = "") -> None:
        self.port = port
        self.timeout_s = float(timeout_s)
        self.resend_s = float(resend_s)
        self.where = where
        self._dec = Decoder()
        self._seq = 0
        self._names: list[str] | None = None
        self.load_status: int | None = None
        self.unsaved: bool | None = None
        self._started = False

    # ------------------------------------------------------------------ transport
    def _request(self, msg, match) -> ParamValue | SetupAck:
        seq = self._seq
        self._seq = (self._seq + 1) & 0xFFFF
        frame = encode(msg, seq)
        if not self._started:
            frame = b"\x00" + frame  # ends any partial frame at the vehicle
            self._started = True
        deadline = time.monotonic() + self.timeout_s
        next_send = 0.0
        while True:
            now = time.monotonic()
            if now >= deadline:
                break
            if now >= next_send:
                self.port.write(frame)
                next_send = now + self.resend_s
            if not self.port.wait_readable(min(0.05, max(0.0, deadline - now))):
                continue
            for d in self._dec.feed(self.port.read()):
                m = d.message
                if isinstance(m, ParamValue | SetupAck) and match(m, seq):
                    self.load_status = m.load_status
                    if isinstance(m, ParamValue):
                        self.unsaved = bool(m.unsaved)
                    if m.result == SetupResult.REFUSED_ARMED:
                        raise St3mError(
                            f"the vehicle{self.where} is armed: setup is taken only while it is disarmed; "
                            "disarm it (and land) first"
                        )
                    return m
        raise St3mError(
            f"no answer from the vehicle{self.where} within {self.timeout_s:g} s: setup is taken only on "
            "its USB port (not the radio link) and only while it is disarmed; check --port"
        )

    # ------------------------------------------------------------------ parameters
    def get(self, index: int) -> ParamValue:
        """PARAM_GET ``index``; the answer (result UNKNOWN_PARAM past the last)."""
        return self._request(ParamGet(index), lambda m, _s: isinstance(m, ParamValue) and m.index == index)  # type: ignore[return-value]

    def names(self) -> list[str]:
        """The vehicle's parameter names, by index (asked once)."""
        if self._names is None:
            first = self.get(0)
            names = [first.name_str]
            for i in range(1, first.count):
                names.append(self.get(i).name_str)
            self._names = names
        return list(self._names)

    def index_of(self, name: str) -> int:
        names = self.names()
        if name not in names:
            raise St3mError(f"unknown parameter {name!r}; the vehicle has: {', '.join(names)}")
        return names.index(name)

    def get_all(self) -> dict[str, float]:
        """Every parameter's value, by name, in the vehicle's order."""
        names = self.names()
        return {n: self.get(i).value for i, n in enumerate(names)}

    def value(self, name: str) -> float:
        return self.get(self.index_of(name)).value

    def try_set(self, name: str, value: float) -> tuple[bool, float]:
        """PARAM_SET: (accepted, the value the vehicle holds now)."""
        i = self.index_of(name)
        if not math.isfinite(value):
            raise St3mError(f"{name} must be a finite number, got {value}")
        a = self._request(ParamSet(i, float(value)), lambda m, _s: isinstance(m, ParamValue) and m.index == i)
        assert isinstance(a, ParamValue)
        return a.result == SetupResult.OK, a.value

    def set(self, name: str, value: float) -> float:
        """PARAM_SET, or a clear error when the vehicle refuses the value; returns what it holds."""
        ok, now = self.try_set(name, value)
        if not ok:
            raise St3mError(
                f"the vehicle refused {name} = {value:g}: out of range or inconsistent with the other "
                f"parameters (it keeps {now:g}); see protocol/SPEC.md section 9"
            )
        return now

    def save(self) -> None:
        """PARAM_SAVE: write the parameters to the vehicle's EEPROM."""
        a = self._request(ParamSave(), lambda m, s: isinstance(m, SetupAck) and m.request_seq == s)
        if a.result == SetupResult.NO_STORE:
            raise St3mError(
                f"the vehicle{self.where} has no parameter storage: the values stay until power-off"
            )
        if a.result != SetupResult.OK:
            raise St3mError(
                f"the vehicle{self.where} could not write its EEPROM (result {a.result}); "
                "the new values are live until power-off: try `st3m setup params set` again"
            )
        self.unsaved = False

    # ------------------------------------------------------------------ bench outputs
    def output_test(self, mask: int, value: float, duration_ms: int) -> None:
        """OUTPUT_TEST: drive the outputs in ``mask`` at ``value`` for ``duration_ms`` (props off)."""
        if not 1 <= duration_ms <= OUTPUT_TEST_MAX_MS:
            raise St3mError(f"an output test lasts 1..{OUTPUT_TEST_MAX_MS} ms, got {duration_ms}")
        a = self._request(
            OutputTest(mask, float(value), int(duration_ms)),
            lambda m, s: isinstance(m, SetupAck) and m.request_seq == s,
        )
        if a.result != SetupResult.OK:
            raise St3mError(f"the vehicle refused the output test (mask {mask:#04x}, value {value:g}, "
                            f"{duration_ms} ms): result {a.result}")  # fmt: skip

    def stop(self) -> None:
        """End any output test at once."""
        self._request(OutputTest(0, 0.0, 0), lambda m, s: isinstance(m, SetupAck) and m.request_seq == s)


def read_param_file(path: str | Path) -> dict[str, float]:
    """The ``[params]`` table of a TOML file, every value a finite number; a clear error otherwise."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise St3mError(
            f"parameter file {p} does not exist; write one with `st3m setup params save {p}`"
        ) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise St3mError(f"cannot read parameter file {p}: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise St3mError(f"parameter file {p} is not valid TOML: {exc}") from None
    table = data.get("params")
    if not isinstance(table, dict):
        raise St3mError(f"parameter file {p} has no [params] table (name = value lines under [params])")
    out: dict[str, float] = {}
    for k, v in table.items():
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise St3mError(f"parameter file {p}: {k} must be a finite number, got {v!r}")
        out[k] = float(v)
    return out


def write_param_file(path: str | Path, params: Mapping[str, float], note: str = "") -> None:
    """Write ``params`` as a TOML ``[params]`` table (atomically: a failed write leaves the old file)."""
    p = Path(path)
    lines = ["# st3m vehicle parameters (st3m setup params save / load)"]
    if note:
        lines.append(f"# {note}")
    lines.append("[params]")
    for k, v in params.items():
        lines.append(f"{k} = {float(v)!r}")
    tmp = p.with_name(p.name + ".tmp")
    try:
        tmp.write_text("\n".join(lines) + "\n")
        tmp.replace(p)
    except OSError as exc:
        raise St3mError(f"cannot write parameter file {p}: {exc}") from None


def _set_all(client: SetupClient, want: Mapping[str, float]) -> dict[str, float]:
    """Set what differs, retrying refused values after the others (cross-checks); returns those refused."""
    have = client.get_all()
    todo = {k: v for k, v in want.items() if have.get(k) != v}
    while todo:
        refused = {}
        for k, v in todo.items():
            ok, _ = client.try_set(k, v)
            if not ok:
                refused[k] = v
        if len(refused) == len(todo):
            return refused
        todo = refused
    return {}


def apply_params(client: SetupClient, want: Mapping[str, float]) -> list[str]:
    """Make the vehicle's parameters ``want`` (names checked first); returns the names changed.

    If the vehicle refuses some value, every parameter is put back as it was
    and a :class:`St3mError` names the refused ones: nothing is lost.
    """
    names = client.names()
    unknown = [k for k in want if k not in names]
    if unknown:
        raise St3mError(f"unknown parameter(s) {', '.join(unknown)}; the vehicle has: {', '.join(names)}")
    before = client.get_all()
    refused = _set_all(client, want)
    if refused:
        _set_all(client, before)
        listed = ", ".join(f"{k} = {v:g}" for k, v in refused.items())
        raise St3mError(f"the vehicle refused {listed} (out of range or inconsistent); nothing was changed")
    return [k for k in want if before[k] != want[k]]
