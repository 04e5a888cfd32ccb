"""Link keys for authenticated frames: make, store, read and name them.

A key is 32 random bytes (``secrets.token_bytes``); its id is the first 4 bytes
of SHA-256(key) in lowercase hex, which is what the firmware reports in
KEY_INFO and what ``st3m key id`` prints, so two ends can be compared without
showing the key. A key file holds the key as 64 hex characters and a newline,
is created with mode 0600 and never overwritten; like ssh with a private key,
every reader refuses a file that its group or others may access.
"""

from __future__ import annotations

import hashlib
import os
import secrets
import stat
from pathlib import Path

from st3m.errors import St3mError

__all__ = ["KEY_LEN", "KEY_ID_LEN", "new_key", "key_id", "key_id_bytes", "write_key_file", "read_key_file"]

KEY_LEN = 32
"""Bytes in a link key (the HMAC-SHA256 key of SPEC.md)."""

KEY_ID_LEN = 4
"""Bytes of SHA-256(key) that name it."""


def new_key() -> bytes:
    """Return 32 bytes from the OS's cryptographic random source."""
    return secrets.token_bytes(KEY_LEN)


def key_id_bytes(key: bytes) -> bytes:
    """The first 4 bytes of SHA-256(key): the id KEY_INFO carries."""
    _check_key(key)
    return hashlib.sha256(key).digest()[:KEY_ID_LEN]


def key_id(key: bytes) -> str:
    """The key's id as 8 lowercase hex characters."""
    return key_id_bytes(key).hex()


def _check_key(key: bytes) -> None:
    if not isinstance(key, bytes | bytearray) or len(key) != KEY_LEN:
        raise St3mError(f"a link key is {KEY_LEN} bytes; make one with `st3m key new --out FILE`")


def write_key_file(path: Path | str, key: bytes) -> Path:
    """Write ``key`` as 64 hex characters to a new file with mode 0600.

    Refuses an existing path (a key is never silently replaced: a vehicle
    provisioned with the old one would stop accepting commands).
    """
    _check_key(key)
    p = Path(path)
    try:
        fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        raise St3mError(f"{p} already exists; a key file is never overwritten: pick another --out") from None
    except OSError as exc:
        raise St3mError(f"cannot create key file {p}: {exc.strerror}") from None
    try:
        os.fchmod(fd, 0o600)  # the umask may have removed bits, never added them; be exact anyway
        os.write(fd, (bytes(key).hex() + "\n").encode("ascii"))
    finally:
        os.close(fd)
    return p


def read_key_file(path: Path | str) -> bytes:
    """Read a key file written by :func:`write_key_file`; returns the 32 key bytes.

    Raises :class:`St3mError` (one line, saying how to fix it) when the file is
    missing, not a regular file, accessible by group or others (``chmod 600``),
    or not exactly 64 hex characters.
    """
    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise St3mError(f"key file {p} not found; make one with `st3m key new --out {p}`") from None
    except OSError as exc:
        raise St3mError(f"cannot read key file {p}: {exc.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise St3mError(f"key file {p} is not a regular file")
    if st.st_mode & 0o077:
        raise St3mError(
            f"key file {p} has mode {stat.S_IMODE(st.st_mode):04o}: group or others can access it; "
            f"run `chmod 600 {p}`"
        )
    try:
        text = p.read_text(encoding="ascii").strip()
    except (OSError, UnicodeDecodeError) as exc:
        raise St3mError(f"cannot read key file {p}: {exc}") from None
    if len(text) != 2 * KEY_LEN or any(c not in "0123456789abcdefABCDEF" for c in text):
        raise St3mError(f"key file {p} must hold exactly {2 * KEY_LEN} hex characters (from `st3m key new`)")
    return bytes.fromhex(text)
