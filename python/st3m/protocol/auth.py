"""Judging authenticated frames with a key (``protocol/SPEC.md``, "Authenticated frames").

The codec (:mod:`st3m.protocol.codec`) frames and checks integrity without a
key; this module holds the rules that need one, on both ends:

* :class:`DeviceAuth` is the vehicle's rule for COMMAND and ARM, the Python
  twin of ``st3m_auth_check`` in the firmware core (both are bound to the
  ``auth`` section of ``protocol/vectors.json``): with a key, accept only a
  tag that verifies, the device's session S and a counter above the last one
  accepted; without a key, v1 frames pass and authenticated ones are refused.
* :class:`GroundAuth` is the ground station's: it learns S from the first
  TELEMETRY that verifies, numbers its own frames 1, 2, ... within S (from 1
  again when S changes) and accepts downlink frames only when they verify, carry
  S and a counter above the last one it accepted.

Tags are compared with :func:`hmac.compare_digest` (constant time).
"""

from __future__ import annotations

import hmac
from dataclasses import dataclass
from enum import StrEnum

from st3m.errors import St3mError
from st3m.protocol.codec import Auth, Decoded, auth_tag
from st3m.protocol.keys import KEY_LEN
from st3m.protocol.messages import MessageType

__all__ = ["Verdict", "tag_verifies", "DeviceAuth", "GroundAuth"]

_U32 = 0xFFFFFFFF


class Verdict(StrEnum):
    """The outcome of judging one frame; every value but ACCEPT is a rejection."""

    ACCEPT = "accept"
    UNAUTHENTICATED = "unauthenticated"  # a key is set and the frame has no tag
    NO_KEY = "no_key"  # the frame has a tag and no key is set: unverifiable
    BAD_TAG = "bad_tag"
    SESSION = "session"  # verifies, another session
    REPLAY = "replay"  # verifies, this session, counter not above the last accepted


def _check_key(key: bytes | None) -> bytes | None:
    if key is not None and (not isinstance(key, bytes | bytearray) or len(key) != KEY_LEN):
        raise St3mError(f"a link key is {KEY_LEN} bytes; make one with `st3m key new --out FILE`")
    return None if key is None else bytes(key)


def tag_verifies(key: bytes, d: Decoded) -> bool:
    """True when ``d`` is authenticated and its tag is HMAC-SHA256(key, signed bytes)[:8]."""
    return d.auth is not None and hmac.compare_digest(auth_tag(key, d.auth.signed), d.auth.tag)


@dataclass(slots=True)
class DeviceAuth:
    """The vehicle's receive rule for COMMAND and ARM (mirror of ``st3m_auth_check``).

    Attributes:
        key: the 32-byte key, or None (unprovisioned: protocol v1).
        session: the device's boot session S (u32, non-zero).
        rx_counter: the last counter accepted (0: none yet).
    """

    key: bytes | None
    session: int
    rx_counter: int = 0

    def __post_init__(self) -> None:
        self.key = _check_key(self.key)
        if not 0 < self.session <= _U32:
            raise St3mError(f"a session is a non-zero u32, got {self.session}")

    def check(self, d: Decoded) -> Verdict:
        """Judge one decoded frame; on ACCEPT the counter is remembered."""
        if self.key is None:
            return Verdict.NO_KEY if d.auth is not None else Verdict.ACCEPT
        if d.auth is None:
            return Verdict.UNAUTHENTICATED
        if not tag_verifies(self.key, d):
            return Verdict.BAD_TAG
        if d.auth.session != self.session:
            return Verdict.SESSION
        if d.auth.counter <= self.rx_counter:
            return Verdict.REPLAY
        self.rx_counter = d.auth.counter
        return Verdict.ACCEPT


class GroundAuth:
    """The ground station's side of authentication with one key.

    Learns the session from verifying TELEMETRY, signs outgoing frames with
    it, and judges every downlink frame. A verifying frame of another session
    is taken as the device's reboot (S adopted, own counter back to 1) only
    when the current session has been silent for ``switch_after_us``: a
    recording of an earlier session replayed while the vehicle is talking
    cannot move the station off the live session.

    Args:
        key: the 32-byte link key.
        switch_after_us: silence of the current session, us, before a new one
            is adopted (default 0.3 s: a reboot takes longer; 30 telemetry periods).
    """

    def __init__(self, key: bytes, switch_after_us: int = 300_000) -> None:
        k = _check_key(key)
        if k is None:
            raise St3mError("GroundAuth needs a key")
        self.key: bytes = k
        self.switch_after_us = int(switch_after_us)
        self.session: int | None = None
        self.tx_counter = 0
        self.rx_counter = 0
        self._last_ok_us: int | None = None
        self.sessions_seen = 0

    @property
    def ready(self) -> bool:
        """True once a session is known: commands can be signed."""
        return self.session is not None

    def sign(self) -> Auth:
        """The :class:`~st3m.protocol.codec.Auth` for the next outgoing frame (counter + 1)."""
        if self.session is None:
            raise St3mError("no session yet: wait for the vehicle's first verifying TELEMETRY")
        if self.tx_counter >= _U32:
            raise St3mError("the counter of this session is exhausted: power-cycle the vehicle")
        self.tx_counter += 1
        return Auth(self.key, self.session, self.tx_counter)

    def check(self, d: Decoded, now_us: int) -> Verdict:
        """Judge one downlink frame received at ``now_us`` (host clock, us)."""
        if d.auth is None:
            return Verdict.UNAUTHENTICATED
        if not tag_verifies(self.key, d):
            return Verdict.BAD_TAG
        a = d.auth
        if a.session != self.session:
            silent = self._last_ok_us is None or now_us - self._last_ok_us >= self.switch_after_us
            if d.message.TYPE != MessageType.TELEMETRY or not silent or a.session == 0:
                return Verdict.SESSION
            self.session = a.session
            self.tx_counter = 0
            self.rx_counter = 0
            self.sessions_seen += 1
        if a.counter <= self.rx_counter:
            return Verdict.REPLAY
        self.rx_counter = a.counter
        self._last_ok_us = now_us
        return Verdict.ACCEPT
