"""``st3m setup`` end to end against the sim-device over its USB pty (issue 23, item 3).

The sim-device runs in a thread of this process with its radio pty and a
second pty for USB; the CLI (``st3m.cli.main.main``) opens the USB pty as it
would /dev/ttyACM0, with its answers scripted on stdin. Every firmware output
of every tick is recorded, so the tests check what the motors and servos did,
not only what the CLI printed. Bad input (an unknown parameter, a value out of
range, a malformed file, the radio port, a port that vanished) gives a
one-line error and changes nothing.
"""

from __future__ import annotations

import io
import math
import threading
from pathlib import Path

import pytest

from st3m.cli.main import main
from st3m.firmware.setup import IMAGE_SIZE, load_params
from st3m.link.accel_cal import GRAVITY_M_S2, POSITIONS, six_position
from st3m.sim.params import load_vehicle
from st3m.simdevice import DeviceConfig, PtyPort, SimDevice

pytestmark = pytest.mark.slow


class _Recording(SimDevice):
    """A sim-device that keeps the firmware's outputs of every tick."""

    def __init__(self, *a, **kw) -> None:
        super().__init__(*a, **kw)
        self.log: list = []
        update = self.core.update

        def recorded(now_us: int):
            out = update(now_us)
            self.log.append((now_us, out))
            return out

        self.core.update = recorded  # type: ignore[method-assign]


class _Dev:
    def __init__(self, tmp: Path, eeprom: Path | None = None) -> None:
        self.eeprom_path = eeprom if eeprom is not None else tmp / "eeprom.bin"
        self.usb_link = tmp / "usb"
        cfg = DeviceConfig(speed=1.0, imu_noise=False, eeprom=self.eeprom_path)
        self.radio = PtyPort(tmp / "radio")
        self.dev = _Recording(load_vehicle(), cfg, [self.radio], usb=PtyPort(self.usb_link))
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.dev.run, args=(self.stop,), daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.stop.set()
        self.thread.join(10.0)

    def outputs_since(self, i: int) -> list:
        return [o for _, o in self.dev.log[i:]]


@pytest.fixture(scope="module")
def dev(tmp_path_factory):
    d = _Dev(tmp_path_factory.mktemp("setup"))
    yield d
    d.close()


def _cli(capsys, monkeypatch, args: list[str], stdin: str = "") -> tuple[int, str, str]:
    monkeypatch.setattr("sys.stdin", io.StringIO(stdin))
    rc = main(["setup", *args])
    out = capsys.readouterr()
    return rc, out.out, out.err


def _values(capsys, monkeypatch, dev: _Dev) -> dict[str, float]:
    rc, out, _ = _cli(capsys, monkeypatch, ["params", "get", "--port", str(dev.usb_link)])
    assert rc == 0
    return {k: float(v) for k, v in (line.split(" = ") for line in out.splitlines() if " = " in line)}


def test_params_get_set_save_and_refusals(dev, capsys, monkeypatch, tmp_path):
    usb = str(dev.usb_link)
    rc, out, _ = _cli(capsys, monkeypatch, ["params", "get", "--port", usb])
    assert rc == 0 and "blank (never saved)" in out  # the load status reaches the ground
    before = _values(capsys, monkeypatch, dev)
    assert len(before) == 20 and before["esc_max_us"] == 2000.0

    rc, out, _ = _cli(capsys, monkeypatch, ["params", "set", "esc_max_us", "1900", "--port", usb])
    assert rc == 0 and "esc_max_us = 1900 (was 2000), stored" in out
    img = dev.eeprom_path.read_bytes()
    assert len(img) == IMAGE_SIZE and load_params(img, dev.dev.core.config).status == 0

    # refused values change nothing, with one line each
    for args, msg in (
        (["esc_max_us", "2400"], "refused esc_max_us = 2400"),
        (["esc_min_us", "1950"], "refused esc_min_us = 1950"),
        (["axis_map_x", "1.5"], "refused axis_map_x = 1.5"),
        (["no_such_param", "1"], "unknown parameter 'no_such_param'"),
        (["esc_max_us", "fast"], "takes a number"),
    ):
        rc, _, err = _cli(capsys, monkeypatch, ["params", "set", *args, "--port", usb])
        assert rc == 2 and msg in err and err.count("\n") == 1, err
    assert _values(capsys, monkeypatch, dev)["esc_max_us"] == 1900.0

    # the radio port never answers setup frames; a port that is gone is one line too
    rc, _, err = _cli(
        capsys, monkeypatch, ["params", "get", "--port", str(dev.radio.url), "--timeout", "0.5"]
    )
    assert rc == 2 and "only on its USB port" in err
    rc, _, err = _cli(capsys, monkeypatch, ["params", "get", "--port", str(tmp_path / "gone")])
    assert rc == 2 and "cannot open" in err and err.count("\n") == 1


def test_params_file_save_diff_load_and_bad_files(dev, capsys, monkeypatch, tmp_path):
    usb = str(dev.usb_link)
    f = tmp_path / "p.toml"
    rc, out, _ = _cli(capsys, monkeypatch, ["params", "save", str(f), "--port", usb])
    assert rc == 0 and "wrote 20 parameters" in out
    saved = f.read_text()
    rc, out, _ = _cli(capsys, monkeypatch, ["params", "diff", str(f), "--port", usb])
    assert rc == 0 and out.strip().endswith("0 differ")

    # a consistent change of a whole range: the order is found (max first, then min)
    f.write_text(saved.replace("esc_min_us = 1000.0", "esc_min_us = 1950.0").replace(
        "esc_max_us = 1900.0", "esc_max_us = 2100.0"))  # fmt: skip
    rc, out, _ = _cli(capsys, monkeypatch, ["params", "diff", str(f), "--port", usb])
    assert "esc_min_us: vehicle 1000, file 1950" in out and "2 differ" in out
    rc, out, _ = _cli(capsys, monkeypatch, ["params", "load", str(f), "--port", usb])
    assert rc == 0 and "2 changed, stored" in out
    v = _values(capsys, monkeypatch, dev)
    assert (v["esc_min_us"], v["esc_max_us"]) == (1950.0, 2100.0)

    # bad files: nothing changes
    bad = tmp_path / "bad.toml"
    for text, msg in (
        ("[params\nesc_min_us = 1", "not valid TOML"),
        ("esc_min_us = 1000.0\n", "no [params] table"),
        ("[params]\nesc_min_us = 'low'\n", "must be a finite number"),
        ("[params]\nesc_min_us = inf\n", "must be a finite number"),
        ("[params]\nwarp_drive = 1.0\n", "unknown parameter(s) warp_drive"),
        (
            "[params]\nesc_min_us = 1200.0\nesc_max_us = 2400.0\n",
            "refused esc_max_us = 2400 (out of range or inconsistent); nothing was changed",
        ),
        ("[params]\nservo_min_us_1 = 1600.0\n", "refused servo_min_us_1 = 1600"),  # centre 1500 below it
    ):
        bad.write_text(text)
        rc, _, err = _cli(capsys, monkeypatch, ["params", "load", str(bad), "--port", usb])
        assert rc == 2 and msg in err and err.count("\n") == 1, (text, err)
        assert _values(capsys, monkeypatch, dev) == v
    rc, _, err = _cli(capsys, monkeypatch, ["params", "load", str(tmp_path / "none.toml"), "--port", usb])
    assert rc == 2 and "does not exist" in err
    # back as before for the other tests
    f.write_text(saved)
    assert _cli(capsys, monkeypatch, ["params", "load", str(f), "--port", usb])[0] == 0


def test_motors_spin_one_esc_for_the_time_asked_and_stop(dev, capsys, monkeypatch):
    usb = str(dev.usb_link)
    i0 = len(dev.dev.log)
    rc, _, err = _cli(capsys, monkeypatch, ["motors", "--port", usb, "--motor", "2"], "props on\n")
    assert rc == 2 and "not confirmed" in err
    assert all(o.throttle == (0.0, 0.0, 0.0) for o in dev.outputs_since(i0))

    i0 = len(dev.dev.log)
    rc, out, _ = _cli(capsys, monkeypatch, ["motors", "--port", usb, "--motor", "2", "--throttle", "0.15",
                                            "--seconds", "0.5"], "props off\ny\n")  # fmt: skip
    assert rc == 0 and "motor 2: stopped" in out
    outs = dev.outputs_since(i0)
    spun = [o for o in outs if o.throttle[1] > 0.0]
    assert 400 <= len(spun) <= 600  # 0.5 s of 1 ms ticks (the stop follows the CLI's wall clock)
    assert all(math.isclose(o.throttle[1], 0.15, rel_tol=1e-6) for o in spun)
    assert all(o.throttle[0] == 0.0 and o.throttle[2] == 0.0 and o.state == 0 for o in outs)
    assert outs[-1].throttle == (0.0, 0.0, 0.0)
    rc, _, err = _cli(capsys, monkeypatch, ["motors", "--port", usb, "--throttle", "0.9"], "props off\n")
    assert rc == 2 and "--throttle takes" in err


def test_esc_range_calibration_holds_max_then_min(dev, capsys, monkeypatch):
    usb = str(dev.usb_link)
    i0 = len(dev.dev.log)
    rc, out, _ = _cli(capsys, monkeypatch, ["esc", "--port", usb], "props off\n\n\n\n")
    assert rc == 0 and "calibrated to 1000..1900 us" in out
    outs = dev.outputs_since(i0)
    full = [i for i, o in enumerate(outs) if o.esc_us == (1900.0, 1900.0, 1900.0)]
    assert full, "the ESCs never saw esc_max_us"
    after = outs[full[-1] + 1 :]
    assert after and all(o.esc_us == (1000.0, 1000.0, 1000.0) for o in after)
    assert outs[-1].throttle == (0.0, 0.0, 0.0)
    i0 = len(dev.dev.log)
    rc, _, err = _cli(capsys, monkeypatch, ["esc", "--port", usb], "props off\n")  # input ends mid-step
    assert rc == 2 and "no answer (end of input)" in err
    assert all(o.throttle == (0.0, 0.0, 0.0) for o in dev.outputs_since(i0))


def test_servos_move_and_keep_a_centre(dev, capsys, monkeypatch):
    usb = str(dev.usb_link)
    idle_before = dev.dev.log[-1][1].servo_us[0]
    i0 = len(dev.dev.log)
    script = "centre\n3000\nwiggle\n1620\ncentre\nnext\nnext\ny\n"
    rc, out, _ = _cli(capsys, monkeypatch, ["servos", "--port", usb], script)
    assert rc == 0, out
    assert "move the servo first" in out and "500..2500 us, got 3000" in out and "not a pulse" in out
    assert "servo_center_us_1 = 1620" in out and "servos: stored" in out
    assert any(o.servo_us[0] == 1620.0 for o in dev.outputs_since(i0))  # it moved there
    assert _values(capsys, monkeypatch, dev)["servo_center_us_1"] == 1620.0
    assert math.isclose(dev.dev.log[-1][1].servo_us[0] - idle_before, 120.0, abs_tol=1e-3)  # live: idle moved
    _cli(capsys, monkeypatch, ["params", "set", "servo_center_us_1", "1500", "--port", usb])


def test_imu_on_a_vehicle_that_never_moves_refuses_and_keeps_the_calibration(dev, capsys, monkeypatch):
    usb = str(dev.usb_link)
    _cli(capsys, monkeypatch, ["params", "set", "accel_bias_x", "0.25", "--port", usb])
    rc, out, err = _cli(capsys, monkeypatch, ["imu", "--port", usb, "--link", str(dev.radio.url),
                                              "--samples", "20"], "\n" * 6)  # fmt: skip
    assert "position 1/6: 20 samples" in out and "position 6/6" in out
    assert rc == 2 and "position 'upside down'" in err  # the sim-device sits level throughout
    assert _values(capsys, monkeypatch, dev)["accel_bias_x"] == 0.25
    _cli(capsys, monkeypatch, ["params", "set", "accel_bias_x", "0", "--port", usb])


def test_six_position_known_answer():
    g = GRAVITY_M_S2
    bias, scale = (0.2, -0.1, 0.3), (1.02, 0.98, 1.05)
    means = []
    for _, axis, sign in POSITIONS:  # raw readings of a part with that bias and scale
        m = [bias[k] for k in range(3)]
        m[axis] += sign * g / scale[axis]
        means.append(tuple(m))
    b, s = six_position(means)
    assert all(math.isclose(x, y, abs_tol=1e-9) for x, y in zip(b, bias, strict=True))
    assert all(math.isclose(x, y, rel_tol=1e-9) for x, y in zip(s, scale, strict=True))


def test_stored_parameters_survive_a_restart_and_a_corrupt_image_says_so(tmp_path, capsys, monkeypatch):
    ee = tmp_path / "ee.bin"
    (tmp_path / "a").mkdir()
    d = _Dev(tmp_path / "a", ee)
    try:
        rc, _, _ = _cli(
            capsys, monkeypatch, ["params", "set", "hover_throttle", "0.42", "--port", str(d.usb_link)]
        )
        assert rc == 0
    finally:
        d.close()
    assert load_params(ee.read_bytes(), d.dev.core.config).status == 0
    (tmp_path / "b").mkdir()
    d = _Dev(tmp_path / "b", ee)
    try:
        assert d.dev.params_loaded.status_name == "ok"
        rc, out, _ = _cli(capsys, monkeypatch, ["params", "get", "hover_throttle", "--port", str(d.usb_link)])
        assert rc == 0 and "hover_throttle = 0.42" in out and "note:" not in out
    finally:
        d.close()
    img = bytearray(ee.read_bytes())
    img[30] ^= 0x10
    ee.write_bytes(bytes(img))
    (tmp_path / "c").mkdir()
    d = _Dev(tmp_path / "c", ee)
    try:
        assert d.dev.params_loaded.status_name == "bad-crc"
        rc, out, _ = _cli(capsys, monkeypatch, ["params", "get", "hover_throttle", "--port", str(d.usb_link)])
        assert rc == 0 and "corrupt (bad CRC)" in out and "hover_throttle = 0.42" not in out
    finally:
        d.close()
