"""The ground station's link guard: authentication, session changes, the second-sender warning."""

from __future__ import annotations

from st3m.link.guard import LinkGuard
from st3m.protocol import Command, Decoder, Telemetry, encode
from st3m.protocol.codec import Auth

KEY = bytes(range(32))
S = 0xABCD_0001
CMD = Command((0.0,) * 3, (0.0, 0.0))


def _tel(lcs: int, counter: int | None, session: int = S, key: bytes = KEY):
    t = Telemetry(0, (0.0,) * 3, (0.0,) * 3, (1.0, 0.0, 0.0, 0.0), lcs, 0, 0)
    auth = None if counter is None else Auth(key, session, counter)
    (d,) = Decoder().feed(encode(t, 1, auth))
    return d


def test_with_key_only_verifying_fresh_frames_pass_and_commands_are_signed():
    g = LinkGuard(KEY)
    assert g.sign(CMD, 0) is None  # no session yet: nothing to sign with
    ok, ev = g.accept(_tel(0, 1), 0)
    assert ok and [e.what for e in ev] == ["session"] and "630dcd29" in ev[0].msg
    assert g.sign(CMD, 1) == Auth(KEY, S, 1) and g.sign(CMD, 2).counter == 2
    for bad, what in (
        (_tel(1, None), "refused_unauthenticated"),
        (_tel(1, 9, key=bytes(32)), "refused_bad_tag"),
        (_tel(1, 1), "refused_replay"),
        (_tel(1, 9, session=S + 1), "refused_session"),
    ):
        ok, ev = g.accept(bad, 10_000)
        assert not ok and [e.what for e in ev] == [what]
    assert g.counts["rx_refused"] == 4
    ok, ev = g.accept(_tel(2, 2), 20_000)
    assert ok and ev == []
    ok, ev = g.accept(_tel(2, 2), 30_000)  # a second replay within the repeat time: counted, not shown
    assert not ok and ev == [] and g.counts["rx_refused"] == 5


def test_reboot_switches_session_and_restarts_the_counter():
    g = LinkGuard(KEY)
    g.accept(_tel(0, 1), 0)
    g.sign(CMD, 0)
    ok, ev = g.accept(_tel(0, 1, session=S + 5), 1_000_000)  # the old session silent for 1 s
    assert ok and "rebooted" in ev[0].msg
    assert g.sign(CMD, 1).counter == 1


def test_second_sender_is_reported_with_or_without_key():
    for key in (None, KEY):
        g = LinkGuard(key)
        n = iter(range(1, 100))
        g.accept(_tel(0, next(n) if key else None), 0)
        for seq in range(5):
            g.sign(CMD, seq)
        ok, ev = g.accept(_tel(4, next(n) if key else None), 10_000)
        assert ok and ev == []  # our own COMMAND echoed
        ok, ev = g.accept(_tel(777, next(n) if key else None), 20_000)
        assert ok and [e.what for e in ev] == ["second_sender"] and "777" in ev[0].msg
        assert g.counts["foreign_acks"] == 1
        ok, ev = g.accept(_tel(999, next(n) if key else None), 30_000)
        assert ev == [] and g.counts["foreign_acks"] == 2  # counted, shown later (rate limit)
        ok, ev = g.accept(_tel(0, next(n) if key else None), 40_000)  # seq 0 was ours
        assert g.counts["foreign_acks"] == 2


def test_without_key_signed_telemetry_is_flagged_once():
    g = LinkGuard(None)
    ok, ev = g.accept(_tel(0, 1), 0)
    assert ok and [e.what for e in ev] == ["vehicle_signs"]
    ok, ev = g.accept(_tel(0, 2), 10_000)
    assert ok and ev == []
