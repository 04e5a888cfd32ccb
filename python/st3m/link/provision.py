"""Provisioning a vehicle's link key over USB (SPEC.md section 8.5).

:func:`provision` sends KEY_SET with the key to the vehicle's USB serial port
and waits for the KEY_INFO answer, checking that the vehicle now holds a key
with the same id. :func:`clear` sends KEY_CLEAR and checks that the vehicle
answers that it holds no key (its link is then unauthenticated again). The
firmware takes both only on USB and only while disarmed; a radio port or an
armed vehicle never answers, which is reported.
"""

from __future__ import annotations

import time
from typing import Protocol

from st3m.errors import St3mError
from st3m.protocol import Decoder, encode
from st3m.protocol.keys import key_id, key_id_bytes
from st3m.protocol.messages import KeyClear, KeyInfo, KeySet

__all__ = ["clear", "provision"]


class _Port(Protocol):
    def write(self, data: bytes) -> None: ...
    def read(self) -> bytes: ...
    def wait_readable(self, timeout: float) -> bool: ...


def provision(port: _Port, key: bytes, timeout_s: float = 3.0, resend_s: float = 0.5, where: str = "") -> str:
    """Send KEY_SET(``key``) on ``port`` until a KEY_INFO answers; returns the vehicle's key id (hex).

    Raises :class:`St3mError` when no KEY_INFO arrives within ``timeout_s`` (wall
    clock) or when its id is not the key's.
    """
    want = key_id_bytes(key)
    info = _exchange(port, KeySet(bytes(key)), timeout_s, resend_s, where, "KEY_SET")
    if not info.key_set or info.key_id != want:
        got = info.key_id.hex() if info.key_set else "none"
        raise St3mError(f"the vehicle{where} answered with key id {got}, not {key_id(key)}: "
                        "provisioning failed; try again")  # fmt: skip
    return info.key_id.hex()


def clear(port: _Port, timeout_s: float = 3.0, resend_s: float = 0.5, where: str = "") -> None:
    """Send KEY_CLEAR on ``port`` until a KEY_INFO answers; check the vehicle now holds no key.

    Raises :class:`St3mError` when no KEY_INFO arrives within ``timeout_s`` (wall
    clock) or when the vehicle still reports a key.
    """
    info = _exchange(port, KeyClear(), timeout_s, resend_s, where, "KEY_CLEAR")
    if info.key_set:
        raise St3mError(f"the vehicle{where} still holds key {info.key_id.hex()} after KEY_CLEAR: try again")


def _exchange(port: _Port, message: KeySet | KeyClear, timeout_s: float, resend_s: float, where: str,
              name: str) -> KeyInfo:  # fmt: skip
    """Send ``message`` every ``resend_s`` until a KEY_INFO arrives (returned) or ``timeout_s`` passes."""
    frame = b"\x00" + encode(message, 0)  # the 0x00 ends any partial frame at the vehicle
    dec = Decoder()
    deadline = time.monotonic() + timeout_s
    next_send = 0.0
    while time.monotonic() < deadline:
        now = time.monotonic()
        if now >= next_send:
            port.write(frame)
            next_send = now + resend_s
        if not port.wait_readable(min(0.05, max(0.0, deadline - now))):
            continue
        for d in dec.feed(port.read()):
            if isinstance(d.message, KeyInfo):
                return d.message
    raise St3mError(
        f"no KEY_INFO from the vehicle{where} within {timeout_s:g} s: {name} is taken only on its USB "
        "port (not the radio) and only while it is disarmed; check --port"
    )
