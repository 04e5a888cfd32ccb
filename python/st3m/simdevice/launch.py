"""Start ``st3m sim-device`` as a child process (for ``st3m demo``, ``st3m bench link`` and the tests).

:class:`SimDeviceProcess` runs ``python -m st3m.cli.main sim-device ARGS``,
waits for its ``READY {json}`` line (the pty path, the TCP URL, ...) and
stops it with SIGINT (by its pid) so it closes its ports and writes its
summary. :func:`free_udp_port` picks a loopback port for the side channel.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from typing import Any

from st3m.errors import St3mError

__all__ = ["SimDeviceProcess", "free_udp_port", "READY_PREFIX"]

READY_PREFIX = "READY "


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class SimDeviceProcess:
    """A running sim-device; ``ready`` holds its READY record, ``lines`` its output."""

    def __init__(self, args: list[str], timeout_s: float = 60.0) -> None:
        cmd = [sys.executable, "-m", "st3m.cli.main", "sim-device", *args]
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env
        )
        self.lines: list[str] = []
        self.ready: dict[str, Any] = {}
        got = threading.Event()

        def reader() -> None:
            assert self.proc.stdout is not None
            for line in self.proc.stdout:
                self.lines.append(line.rstrip("\n"))
                if line.startswith(READY_PREFIX) and not got.is_set():
                    self.ready = json.loads(line[len(READY_PREFIX) :])
                    got.set()
            got.set()

        self._reader = threading.Thread(target=reader, daemon=True)
        self._reader.start()
        # the first start may build the firmware core and compile numba kernels
        if not got.wait(timeout_s) or not self.ready:
            self.stop()
            raise St3mError("st3m sim-device did not start:\n" + "\n".join(self.lines[-20:]))

    @property
    def pty(self) -> str:
        return str(self.ready.get("pty_link") or self.ready["pty"])

    @property
    def usb(self) -> str:
        """The USB pty (setup and key frames)."""
        return str(self.ready["usb"])

    def alive(self) -> bool:
        return self.proc.poll() is None

    def signal(self, sig: int) -> None:
        if self.alive():
            self.proc.send_signal(sig)

    def stop(self, timeout_s: float = 10.0) -> int:
        """SIGINT, then wait (SIGKILL this process only if it does not end)."""
        if self.alive():
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._reader.join(2.0)
        return int(self.proc.returncode or 0)

    def wait(self, timeout_s: float) -> int:
        try:
            return int(self.proc.wait(timeout_s))
        finally:
            self._reader.join(2.0)

    def __enter__(self) -> SimDeviceProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        with contextlib.suppress(Exception):
            self.stop()
        time.sleep(0)
