"""The ground station's serial port: any pyserial URL, non-blocking, with loss detection.

``/dev/ttyACM0`` (USB), ``/dev/rfcomm0`` (Bluetooth), a pty path or symlink
from ``st3m sim-device``, or ``socket://127.0.0.1:PORT``: all are opened with
``serial.serial_for_url``. Reads and writes never block the control loop;
a port that vanishes (unplugged, Bluetooth dropped, the sim-device cut the
link) raises :class:`PortLost`, and :meth:`LinkPort.try_open` reopens it.
"""

from __future__ import annotations

import contextlib
import os
import select
import stat

from st3m.errors import St3mError

__all__ = ["LinkPort", "PortLost", "port_problem"]


class PortLost(St3mError):
    """The port went away (read or write failed); reopen it with :meth:`LinkPort.try_open`."""


def port_problem(url: str) -> str | None:
    """Why ``url`` can never be a link port, or None if it may be one (now or once it appears).

    Refused at once rather than retried: a folder, a regular file, a device that is not a
    terminal (``/dev/null``), and a ``socket://`` URL without ``host:PORT``. A path that does not
    exist yet is not a problem: a pty or a Bluetooth device may appear later.
    """
    if url.startswith("socket://"):
        host, sep, port = url[len("socket://") :].partition(":")
        if not host or not sep or not port.isdigit() or not 0 < int(port) < 65536:
            return f"{url} is not socket://HOST:PORT (for example socket://127.0.0.1:5760)"
        return None
    if "://" in url:
        return None  # another pyserial URL handler (loop://, rfc2217://, ...): pyserial judges it
    try:
        st = os.stat(url)
    except OSError:
        return None
    if stat.S_ISDIR(st.st_mode):
        return f"{url} is a folder, not a serial port"
    if stat.S_ISREG(st.st_mode):
        return f"{url} is a regular file, not a serial port"
    if stat.S_ISCHR(st.st_mode):
        try:
            fd = os.open(url, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError:
            return None  # busy or not ours yet: try_open says why, and retries
        try:
            if not os.isatty(fd):
                return f"{url} is a device but not a serial port (not a terminal)"
        finally:
            os.close(fd)
    return None


class LinkPort:
    """A pyserial port opened by URL (``baudrate`` matters only for real UARTs).

    Raises :class:`St3mError` at once for a URL that can never work (:func:`port_problem`).
    """

    def __init__(self, url: str, baudrate: int = 115200) -> None:
        why = port_problem(url)
        if why is not None:
            raise St3mError(
                f"cannot use {why}. Give the pty from `st3m sim-device`, a serial device "
                "(/dev/ttyACM0, /dev/rfcomm0) or socket://HOST:PORT"
            )
        self.url = url
        self.baudrate = baudrate
        self._ser = None
        self._fd: int | None = None
        self._raw_fd: int | None = None
        self.last_error = ""
        self.bytes_in = 0
        self.bytes_out = 0

    @property
    def is_open(self) -> bool:
        return self._ser is not None

    def try_open(self) -> bool:
        """Open the port; False (with :attr:`last_error`) if it is not there (yet)."""
        import serial

        self.close()
        try:
            ser = serial.serial_for_url(self.url, baudrate=self.baudrate, timeout=0, write_timeout=0.05)
        except (serial.SerialException, OSError, ValueError) as exc:
            self.last_error = str(exc)
            return False
        with contextlib.suppress(Exception):
            ser.reset_input_buffer()  # stale bytes from before we were listening
        self._ser = ser
        try:
            self._fd = ser.fileno()
        except Exception:  # a URL handler without a file descriptor: poll instead of select
            self._fd = None
        # a tty (real UART, pty) is written straight to its descriptor: pyserial's write
        # selects for writability first, which costs more than the frame
        self._raw_fd = self._fd if (self._fd is not None and type(ser).__name__ == "Serial"
                                    and hasattr(ser, "fd")) else None  # fmt: skip
        self.last_error = ""
        return True

    def open(self) -> None:
        if not self.try_open():
            raise St3mError(
                f"cannot open {self.url}: {self.last_error}. Check the path (a pty from `st3m sim-device`, "
                "/dev/ttyACM0, /dev/rfcomm0) or the URL (socket://127.0.0.1:PORT)"
            )

    def wait_readable(self, timeout: float) -> bool:
        """Block up to ``timeout`` s until bytes can be read (True) or not (False)."""
        if self._ser is None:
            return False
        if self._fd is None:
            return True
        try:
            r, _, _ = select.select([self._fd], [], [], timeout)
        except (OSError, ValueError) as exc:
            self._lost(exc)
        return bool(r)

    def read(self) -> bytes:
        """Whatever has arrived (possibly nothing); raises :class:`PortLost`."""
        import serial

        if self._ser is None:
            raise PortLost(f"{self.url} is not open")
        try:
            data = self._ser.read(4096)
        except (serial.SerialException, OSError) as exc:
            self._lost(exc)
        self.bytes_in += len(data)
        return data

    def write(self, data: bytes) -> None:
        """Send ``data``; raises :class:`PortLost`."""
        import serial

        if self._ser is None:
            raise PortLost(f"{self.url} is not open")
        if self._raw_fd is not None:
            try:
                n = os.write(self._raw_fd, data)
            except BlockingIOError:
                return  # the output buffer is full: the frame is lost, the next one follows
            except OSError as exc:
                self._lost(exc)
            if n < len(data):  # partial: finish through pyserial (rare)
                data = data[n:]
            else:
                self.bytes_out += n
                return
        try:
            self._ser.write(data)
        except serial.SerialTimeoutException:
            return  # the link is congested: the frame is lost, the next one follows
        except (serial.SerialException, OSError) as exc:
            self._lost(exc)
        self.bytes_out += len(data)

    def _lost(self, exc: BaseException):
        self.close()
        self.last_error = str(exc)
        raise PortLost(f"{self.url} vanished: {exc}")

    def close(self) -> None:
        if self._ser is not None:
            with contextlib.suppress(Exception):
                self._ser.close()
        self._ser = None
        self._fd = None
        self._raw_fd = None
