"""The ground station's guard on the link: authentication and a second sender's trace.

Pure (no I/O): the shell (:mod:`st3m.link.loop`) passes every decoded frame
and every frame it sends, and shows the events it gets back.

* With a key (``st3m link --key FILE``) the guard is the station's side of
  SPEC.md section 8 (:class:`st3m.protocol.auth.GroundAuth`): only
  authenticated TELEMETRY and STATUS that verify, carry the vehicle's session
  and a counter above the last one accepted reach the supervisor; everything
  else is dropped and reported. Outgoing frames are signed with the learned
  session and the station's own counter (1 again whenever the session changes).
* Without a key, authenticated frames from a provisioned vehicle are passed
  on (their content is readable) with a warning that commands will be refused.
* With or without a key, a TELEMETRY whose ``last_cmd_seq`` echoes a COMMAND
  sequence number this station never sent means that a second sender is
  commanding the vehicle: reported.

Events are rate limited: the first of each kind at once, then at most one
per ``repeat_s`` with the count since the last report.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

from st3m.protocol.auth import GroundAuth, Verdict
from st3m.protocol.codec import Auth, Decoded
from st3m.protocol.keys import key_id
from st3m.protocol.messages import Command, Message, NavUplink, Telemetry

__all__ = ["GuardEvent", "LinkGuard"]

_WHY = {
    Verdict.UNAUTHENTICATED: "an unauthenticated frame",
    Verdict.BAD_TAG: "a frame whose tag does not verify (forged, or another key)",
    Verdict.SESSION: "a frame of another session (a recording of an earlier boot?)",
    Verdict.REPLAY: "a replayed frame (counter not above the last accepted)",
}
_SENT_MEMORY = 4096  # COMMAND sequence numbers remembered (41 s at 100 Hz)


@dataclass(frozen=True, slots=True)
class GuardEvent:
    """Something the operator should see: ``what`` (a log key) and a one-line message."""

    what: str
    msg: str


@dataclass
class _Limiter:
    repeat_us: int
    last_us: dict[str, int] = field(default_factory=dict)
    pending: dict[str, int] = field(default_factory=dict)

    def due(self, what: str, now_us: int) -> int | None:
        """The count to report for ``what`` now, or None (not yet: counted)."""
        self.pending[what] = self.pending.get(what, 0) + 1
        last = self.last_us.get(what)
        if last is not None and now_us - last < self.repeat_us:
            return None
        self.last_us[what] = now_us
        return self.pending.pop(what)


class LinkGuard:
    """Judge received frames, sign sent ones, watch the command echo.

    Args:
        key: the 32-byte link key, or None (protocol v1).
        repeat_s: least time between two reports of one kind, s.
    """

    def __init__(self, key: bytes | None, repeat_s: float = 5.0) -> None:
        self.auth = GroundAuth(key) if key is not None else None
        self.key_id = key_id(key) if key is not None else None
        self._limit = _Limiter(int(repeat_s * 1e6))
        self._sent: deque[int] = deque()
        self._sent_set: dict[int, int] = {}
        self._own_echo_seen = False
        self.counts: dict[str, int] = {"rx_refused": 0, "foreign_acks": 0, "signed_sent": 0}
        self._warned_signed = False
        self._session: int | None = None

    # ------------------------------------------------------------------ receiving
    def accept(self, d: Decoded, now_us: int) -> tuple[bool, list[GuardEvent]]:
        """Whether ``d`` may reach the supervisor, and the events to show."""
        events: list[GuardEvent] = []
        if self.auth is None:
            if d.auth is not None and not self._warned_signed:
                self._warned_signed = True
                msg = "the vehicle signs its telemetry (it has a key): fly with --key FILE"
                events.append(GuardEvent("vehicle_signs", msg))
            return True, events + self._echo(d, now_us)
        v = self.auth.check(d, now_us)
        if v is not Verdict.ACCEPT:
            self.counts["rx_refused"] += 1
            n = self._limit.due(f"refused_{v.value}", now_us)
            if n is not None:
                more = f" ({n} since the last report)" if n > 1 else ""
                events.append(GuardEvent(f"refused_{v.value}", f"refused {_WHY.get(v, v.value)}{more}"))
            return False, events
        if self.auth.session != self._session:
            old, self._session = self._session, self.auth.session
            self._own_echo_seen = False
            if old is None:
                msg = f"authenticated link: key {self.key_id}, vehicle session {self._session:#010x}"
            else:
                msg = f"the vehicle rebooted: new session {self._session:#010x}; our counter restarts at 1"
            events.append(GuardEvent("session", msg))
        return True, events + self._echo(d, now_us)

    def _echo(self, d: Decoded, now_us: int) -> list[GuardEvent]:
        m = d.message
        if not isinstance(m, Telemetry):
            return []
        lcs = m.last_cmd_seq
        if lcs in self._sent_set:
            self._own_echo_seen = True
            return []
        if lcs == 0 and not self._own_echo_seen:
            return []  # the vehicle's value before it applied any COMMAND
        self.counts["foreign_acks"] += 1
        n = self._limit.due("second_sender", now_us)
        if n is None:
            return []
        more = f" ({n} such frames since the last report)" if n > 1 else ""
        return [GuardEvent("second_sender", f"SECOND SENDER: the vehicle applied COMMAND seq {lcs}, "
                           f"which this station never sent{more}")]  # fmt: skip

    # ------------------------------------------------------------------ sending
    def sign(self, msg: Message, seq: int) -> Auth | None:
        """The authentication of an outgoing frame (None: send it as v1); remembers the seqs of
        COMMANDs and NAV_UPLINKs (TELEMETRY acknowledges both)."""
        if isinstance(msg, Command | NavUplink):
            self._sent.append(seq)
            self._sent_set[seq] = self._sent_set.get(seq, 0) + 1
            if len(self._sent) > _SENT_MEMORY:
                old = self._sent.popleft()
                self._sent_set[old] -= 1
                if not self._sent_set[old]:
                    del self._sent_set[old]
        if self.auth is None or not self.auth.ready:
            return None
        self.counts["signed_sent"] += 1
        return self.auth.sign()

    @property
    def session(self) -> int | None:
        return None if self.auth is None else self.auth.session
