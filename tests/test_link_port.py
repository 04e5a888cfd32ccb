"""Ports that can never work are refused at once with one line, not retried (st3m.link.port)."""

from __future__ import annotations

import os
import pty

import pytest

from st3m.errors import St3mError
from st3m.link.port import LinkPort, port_problem


@pytest.mark.parametrize(
    ("url", "why"),
    [
        ("/dev/null", "not a serial port (not a terminal)"),
        ("socket://nohost", "is not socket://HOST:PORT"),
        ("socket://:5760", "is not socket://HOST:PORT"),
        ("socket://127.0.0.1:notaport", "is not socket://HOST:PORT"),
        ("socket://127.0.0.1:70000", "is not socket://HOST:PORT"),
    ],
)
def test_ports_that_can_never_work_are_refused(url, why):
    assert why in port_problem(url)
    with pytest.raises(St3mError, match="cannot use .*socket://HOST:PORT"):
        LinkPort(url)


def test_a_folder_and_a_regular_file_are_refused(tmp_path):
    f = tmp_path / "flight.jsonl"
    f.write_text("{}\n")
    assert "is a folder" in port_problem(str(tmp_path))
    assert "is a regular file" in port_problem(str(f))


def test_ports_that_may_work_are_accepted(tmp_path):
    assert port_problem(str(tmp_path / "st3m-pty")) is None  # not there yet: a pty may appear
    assert port_problem("socket://127.0.0.1:5760") is None
    assert port_problem("loop://") is None
    main, sub = pty.openpty()
    try:
        assert port_problem(os.ttyname(sub)) is None  # a terminal: a serial port
    finally:
        os.close(main)
        os.close(sub)
