"""Consistent Overhead Byte Stuffing (COBS), as used by the st3m wire format.

COBS rewrites a byte string so that it contains no 0x00; a single 0x00 then
marks the end of each frame on the wire (see ``protocol/SPEC.md``). The
encoding of ``n`` bytes is ``n + 1 + n // 254`` bytes at most; for the st3m
bodies (at most 57 bytes) it is always exactly ``n + 1``.

Both functions work group by group (a group is one code byte and up to 253
or 254 data bytes) using slices, never byte by byte in Python.
"""

from __future__ import annotations

__all__ = ["encode", "decode", "max_encoded_len"]

_ZERO = b"\x00"


def max_encoded_len(n: int) -> int:
    """Upper bound of ``len(encode(data))`` for ``len(data) == n`` (bytes)."""
    return n + 1 + n // 254


def encode(data: bytes) -> bytes:
    """COBS-encode ``data`` (canonical form, no trailing delimiter).

    The result contains no 0x00 byte. A final group of exactly 254 data bytes
    ends the encoding with no trailing ``0x01`` code (the canonical choice, the
    same as the C encoder ``st3m_cobs_encode``).
    """
    out = bytearray()
    parts = data.split(_ZERO)
    last = len(parts) - 1
    for i, part in enumerate(parts):
        if len(part) < 254:  # the common case: one group per part
            out.append(len(part) + 1)
            out += part
            continue
        pos = 0
        while len(part) - pos >= 254:
            out.append(0xFF)
            out += part[pos : pos + 254]
            pos += 254
        rest = part[pos:]
        if rest or i != last:
            out.append(len(rest) + 1)
            out += rest
    return bytes(out)


def decode(enc: bytes) -> bytes | None:
    """Decode one COBS-encoded frame (without its delimiter).

    Returns the decoded bytes, or ``None`` if ``enc`` is not a valid encoding:
    a 0x00 anywhere in ``enc`` (a frame never contains its delimiter), or a
    code byte that points past the end of ``enc``. An empty input decodes to
    ``b""``.
    """
    if _ZERO in enc:
        return None
    n = len(enc)
    i = 0
    out: list[bytes] = []
    append = out.append
    while i < n:
        code = enc[i]
        j = i + code
        if j > n:
            return None
        append(enc[i + 1 : j])
        if code != 0xFF and j < n:
            append(_ZERO)
        i = j
    return b"".join(out)
