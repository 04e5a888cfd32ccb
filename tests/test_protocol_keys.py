"""Link keys: ids, the key file (0600, never overwritten, refused when others can read it), the CLI."""

from __future__ import annotations

import hashlib
import os
import stat

import pytest

from st3m.cli.main import main
from st3m.errors import St3mError
from st3m.protocol.keys import KEY_LEN, key_id, new_key, read_key_file, write_key_file

TEST_KEY = bytes(range(32))


def test_key_id_known_answer():
    # SHA-256(0x00..0x1f) begins 630dcd29.
    assert hashlib.sha256(TEST_KEY).hexdigest().startswith("630dcd29")
    assert key_id(TEST_KEY) == "630dcd29"


def test_new_keys_are_random_and_sized():
    a, b = new_key(), new_key()
    assert len(a) == KEY_LEN and len(b) == KEY_LEN and a != b


def test_write_then_read_round_trip(tmp_path):
    p = write_key_file(tmp_path / "k", TEST_KEY)
    assert stat.S_IMODE(os.stat(p).st_mode) == 0o600
    assert p.read_text() == TEST_KEY.hex() + "\n"
    assert read_key_file(p) == TEST_KEY


def test_refuses_to_overwrite(tmp_path):
    p = tmp_path / "k"
    p.write_text("precious")
    with pytest.raises(St3mError, match="never overwritten"):
        write_key_file(p, TEST_KEY)
    assert p.read_text() == "precious"


@pytest.mark.parametrize("mode", [0o640, 0o604, 0o644, 0o620, 0o601])
def test_refuses_group_or_other_access(tmp_path, mode):
    p = write_key_file(tmp_path / "k", TEST_KEY)
    os.chmod(p, mode)
    with pytest.raises(St3mError, match="chmod 600"):
        read_key_file(p)
    os.chmod(p, 0o400)
    assert read_key_file(p) == TEST_KEY


@pytest.mark.parametrize("text", ["", "00" * 31, "00" * 33, "zz" * 32, TEST_KEY.hex() + " 00"])
def test_refuses_malformed(tmp_path, text):
    p = tmp_path / "k"
    p.write_text(text)
    os.chmod(p, 0o600)
    with pytest.raises(St3mError, match="64 hex"):
        read_key_file(p)


def test_missing_and_wrong_length_key(tmp_path):
    with pytest.raises(St3mError, match="st3m key new"):
        read_key_file(tmp_path / "nope")
    with pytest.raises(St3mError, match="32 bytes"):
        key_id(b"short")


def test_cli_new_and_id(tmp_path, capsys):
    p = tmp_path / "k.key"
    assert main(["key", "new", "--out", str(p)]) == 0
    out = capsys.readouterr().out
    kid = key_id(read_key_file(p))
    assert kid in out
    assert stat.S_IMODE(os.stat(p).st_mode) == 0o600
    assert main(["key", "id", str(p)]) == 0
    assert capsys.readouterr().out.strip() == kid
    # Second `new` to the same path: refused, file unchanged, exit 2 with one line.
    before = p.read_text()
    assert main(["key", "new", "--out", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert "never overwritten" in err and "\n" not in err
    assert p.read_text() == before
    os.chmod(p, 0o644)
    assert main(["key", "id", str(p)]) == 2
    assert "chmod 600" in capsys.readouterr().err


class _UsbOfCore:
    """The firmware core's USB port as a link port (write -> PORT_USB, read <- its KEY_INFO answers)."""

    def __init__(self, core, port):
        self.core, self.port, self.t = core, port, 1000

    def write(self, data):
        from st3m.firmware.core import PORT_USB

        self.t += 1000
        self.core.feed(data, self.t, self.port)
        self.core.update(self.t)
        if self.port != PORT_USB:
            self.core.read_tx()

    def wait_readable(self, timeout):
        return True

    def read(self):
        return self.core.read_usb_tx()


def test_provision_over_usb_sets_the_key_and_checks_the_id():
    from st3m.firmware.core import PORT_RADIO, PORT_USB, FirmwareCore
    from st3m.link.provision import clear, provision

    core = FirmwareCore()
    core.auth_begin(7, None)
    assert provision(_UsbOfCore(core, PORT_USB), TEST_KEY, timeout_s=1.0) == "630dcd29"
    assert core.key_info() == (True, bytes.fromhex("630dcd29"), 7)
    image = core.take_key_image()
    assert image is not None and image[:4] == b"S3MK" and image[8:40] == TEST_KEY

    clear(_UsbOfCore(core, PORT_USB), timeout_s=1.0)
    assert core.key_info()[0] is False

    radio = FirmwareCore()  # the radio port never takes KEY_SET: no answer, a clear error
    with pytest.raises(St3mError, match="only on its USB"):
        provision(_UsbOfCore(radio, PORT_RADIO), TEST_KEY, timeout_s=0.3)
    assert radio.key_info()[0] is False and radio.counters().key_refused >= 1
    with pytest.raises(St3mError, match="KEY_CLEAR is taken only on its USB"):
        clear(_UsbOfCore(radio, PORT_RADIO), timeout_s=0.3)
