"""The sim-device's serial ports: a pseudo-terminal and a loopback TCP server.

:class:`PtyPort` opens a pseudo-terminal pair in raw mode (no echo, no line
editing: the link is binary) and keeps the slave side open itself, so a
ground station can open, close and reopen ``/dev/pts/N`` freely; an optional
``link`` path is a stable symlink to it, replaced atomically whenever the
pty is recreated (after a cut the kernel may hand out another number).

:class:`TcpPort` listens on ``127.0.0.1:PORT`` (0 picks a free port); pyserial
opens it as ``socket://127.0.0.1:PORT``. **One client is the link at a time:
the first to connect keeps it** until it closes its socket (or dies: the
kernel closes it); any client that connects meanwhile is accepted and closed
at once (it reads end-of-file), counted in ``clients_refused``. A ground
station that is flying is never displaced by a second one started by
mistake; after the first leaves, the next to connect gets the link. Clients
may connect and leave in any order: nothing a client does stops the device.

Both are non-blocking: :meth:`read` returns what has arrived, :meth:`write`
drops what the port cannot take (counted in ``dropped_bytes``), like a UART
whose transmit FIFO overflows. :meth:`close` makes the port vanish (the
ground station's reads fail); :meth:`reopen` brings it back.
"""

from __future__ import annotations

import contextlib
import errno
import os
import socket
import termios
import tty
from pathlib import Path

from st3m.errors import St3mError

__all__ = ["PtyPort", "TcpPort", "LoopbackPort", "Port"]


class PtyPort:
    """A raw pseudo-terminal; ``path`` is the slave device the ground station opens."""

    kind = "pty"

    def __init__(self, link: str | Path | None = None) -> None:
        self.link = Path(link) if link else None
        self.master: int | None = None
        self._slave: int | None = None
        self.path = ""
        self.dropped_bytes = 0
        self.reopen()

    def reopen(self) -> None:
        self.close()
        master, slave = os.openpty()
        tty.setraw(slave, termios.TCSANOW)
        attrs = termios.tcgetattr(slave)
        attrs[3] &= ~termios.ECHO
        termios.tcsetattr(slave, termios.TCSANOW, attrs)
        os.set_blocking(master, False)
        self.master, self._slave = master, slave
        self.path = os.ttyname(slave)
        if self.link is not None:
            tmp = self.link.with_name(self.link.name + ".tmp")
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
            try:
                os.symlink(self.path, tmp)
                os.replace(tmp, self.link)
            except OSError as exc:
                msg = f"cannot create the pty symlink {self.link}: {exc}; choose another --pty-link"
                raise St3mError(msg) from exc

    @property
    def url(self) -> str:
        return str(self.link) if self.link is not None else self.path

    def filenos(self) -> list[int]:
        return [] if self.master is None else [self.master]

    def read(self) -> bytes:
        if self.master is None:
            return b""
        chunks = []
        while True:
            try:
                b = os.read(self.master, 4096)
            except BlockingIOError:
                break
            except OSError as exc:
                if exc.errno == errno.EIO:  # no slave open (never happens: we hold one)
                    break
                raise
            if not b:
                break
            chunks.append(b)
            if len(b) < 4096:
                break
        return b"".join(chunks)

    def write(self, data: bytes) -> None:
        if self.master is None or not data:
            self.dropped_bytes += len(data) if self.master is None else 0
            return
        try:
            n = os.write(self.master, data)
        except (BlockingIOError, OSError):
            n = 0
        self.dropped_bytes += len(data) - n

    def close(self) -> None:
        for fd in (self.master, self._slave):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self.master = self._slave = None
        if self.link is not None and self.link.is_symlink():
            with contextlib.suppress(OSError):
                self.link.unlink()


class TcpPort:
    """A loopback TCP server; the first client holds the link (pyserial: ``socket://127.0.0.1:PORT``)."""

    kind = "tcp"

    def __init__(self, port: int = 0, host: str = "127.0.0.1") -> None:
        self.host = host
        self.port = int(port)
        if not 0 <= self.port <= 65535:
            raise St3mError(f"--tcp takes a TCP port in 0-65535 (0 = a free one), got {self.port}")
        self._srv: socket.socket | None = None
        self._cli: socket.socket | None = None
        self.dropped_bytes = 0
        self.clients_served = 0  # clients that held the link
        self.clients_refused = 0  # clients closed at once: the link was busy
        self.reopen()

    def reopen(self) -> None:
        self.close()
        srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            srv.bind((self.host, self.port))
        except (OSError, OverflowError) as exc:
            srv.close()
            msg = f"cannot listen on {self.host}:{self.port}: {exc}; choose another --tcp port"
            raise St3mError(msg) from exc
        srv.listen(8)
        srv.setblocking(False)
        self._srv = srv
        self.port = srv.getsockname()[1]

    @property
    def url(self) -> str:
        return f"socket://{self.host}:{self.port}"

    @property
    def connected(self) -> bool:
        return self._cli is not None

    def _accept(self) -> None:
        """Take every pending connection: the first becomes the link if it is free, the others are closed."""
        while self._srv is not None:
            try:
                cli, _ = self._srv.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                if exc.errno == errno.ECONNABORTED:  # the client left before we took it
                    continue
                return  # e.g. EMFILE: try again at the next read
            if self._cli is not None:
                with contextlib.suppress(OSError):
                    cli.close()
                self.clients_refused += 1
                continue
            try:
                cli.setblocking(False)
                cli.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            except OSError:
                with contextlib.suppress(OSError):
                    cli.close()
                continue
            self._cli = cli
            self.clients_served += 1

    def _drop_client(self) -> None:
        if self._cli is not None:
            with contextlib.suppress(OSError):
                self._cli.close()
        self._cli = None

    def filenos(self) -> list[int]:
        return [s.fileno() for s in (self._srv, self._cli) if s is not None]

    def read(self) -> bytes:
        """What the link client sent; a client that left is dropped first, then pending ones are taken."""
        chunks: list[bytes] = []
        if self._cli is not None:
            while True:
                try:
                    b = self._cli.recv(4096)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:  # reset by the peer
                    b = b""
                if not b:  # the client went away: free the link
                    self._drop_client()
                    break
                chunks.append(b)
        self._accept()
        return b"".join(chunks)

    def write(self, data: bytes) -> None:
        if self._cli is None or not data:
            self.dropped_bytes += len(data) if self._cli is None else 0
            return
        try:
            n = self._cli.send(data)
        except (BlockingIOError, InterruptedError):
            n = 0
        except OSError:  # broken pipe, reset: the client is gone
            self._drop_client()
            n = 0
        self.dropped_bytes += len(data) - n

    def close(self) -> None:
        for s in (self._cli, self._srv):
            if s is not None:
                with contextlib.suppress(OSError):
                    s.close()
        self._cli = self._srv = None


class LoopbackPort:
    """An in-process port: a ground station in the same process calls :meth:`send` and :meth:`take`.

    The device sees it like any port (:meth:`read`, :meth:`write`); it has no
    descriptor, so it suits an unpaced device (``speed = inf``) that never
    waits on ``select``. Used by ``st3m bench failsafe``.
    """

    kind = "loopback"

    def __init__(self) -> None:
        self._up = bytearray()
        self._down = bytearray()
        self.open = True
        self.dropped_bytes = 0

    @property
    def url(self) -> str:
        return "loopback:"

    def filenos(self) -> list[int]:
        return []

    def send(self, data: bytes) -> None:
        """Bytes from the ground station to the device (lost while the port is closed)."""
        if self.open:
            self._up += data

    def take(self) -> bytes:
        """Everything the device wrote since the last call."""
        b = bytes(self._down)
        self._down.clear()
        return b

    def read(self) -> bytes:
        b = bytes(self._up)
        self._up.clear()
        return b

    def write(self, data: bytes) -> None:
        if self.open:
            self._down += data
        else:
            self.dropped_bytes += len(data)

    def close(self) -> None:
        self.open = False
        self._up.clear()

    def reopen(self) -> None:
        self.open = True


Port = PtyPort | TcpPort | LoopbackPort
