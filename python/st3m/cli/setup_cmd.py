"""``st3m setup``: bring up an airframe over USB (parameters, ESC range, servos, motor test, IMU).

A thin shell over :mod:`st3m.link.setup`. Every step says what it does and
asks before anything moves; anything that can spin a motor asks for the
typed confirmation ``props off``. The vehicle takes these messages only on
its USB port and only while disarmed, and every output test stops by itself
(OUTPUT_TEST lasts at most 5 s), so a ground station that dies mid-step
leaves the motors idle.
"""

from __future__ import annotations

import math
import struct
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer

from st3m.errors import St3mError

__all__ = ["register", "setup_app"]

setup_app = typer.Typer(help="Set up a vehicle over USB: parameters, ESC range, servos, motor test, IMU.")
params_app = typer.Typer(
    help="The vehicle's stored parameters (EEPROM): get, set, diff, save to / load from a file."
)
setup_app.add_typer(params_app, name="params")

PortOpt = Annotated[str, typer.Option("--port", help="The vehicle's USB serial port, e.g. /dev/ttyACM0.")]
TimeoutOpt = Annotated[float, typer.Option("--timeout", help="Wait this long for each answer, s.")]
NoStoreOpt = Annotated[bool, typer.Option("--no-store", help="Change the live values only, not the EEPROM.")]
PROPS_OFF = "props off"


# --------------------------------------------------------------------------- shell helpers


def _ask(prompt: str) -> str:
    """One line from stdin (scripted answers in tests); end of input is a clear error."""
    typer.echo(prompt, nl=False)
    line = sys.stdin.readline()
    if not line:
        typer.echo("")
        raise St3mError("no answer (end of input): stopped; the outputs are idle")
    return line.strip()


def _yes(prompt: str) -> bool:
    return _ask(prompt + " [y/N] ").lower() in ("y", "yes")


def _props_off() -> None:
    typer.echo("Take the propellers OFF: the motors will spin.")
    if _ask(f"Type '{PROPS_OFF}' to confirm: ").lower() != PROPS_OFF:
        raise St3mError(f"not confirmed (type exactly '{PROPS_OFF}'): stopped, nothing spun")


@contextmanager
def _client(port: str, timeout: float) -> Iterator:
    from st3m.link.port import LinkPort
    from st3m.link.setup import LOAD_STATUS_TEXT, SetupClient

    p = LinkPort(port)
    p.open()
    c = SetupClient(p, timeout_s=timeout, where=f" on {port}")
    try:
        first = c.get(0)  # says at once whether the vehicle is there, and how its parameters loaded
        if first.load_status != 0:
            why = LOAD_STATUS_TEXT.get(first.load_status, str(first.load_status))
            typer.echo(f"note: the stored parameters are {why}")
        yield c
    finally:
        try:
            p.close()
        except Exception:  # noqa: BLE001 - a vanished port is already reported
            pass


def _f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def _show(v: float) -> str:
    """The shortest decimal that reads back as the same binary32 (what the vehicle holds)."""
    for digits in range(1, 10):
        x = float(f"{v:.{digits}g}")
        if _f32(x) == v:
            text = repr(x)
            return text[:-2] if text.endswith(".0") else text
    return repr(v)


class _Hold:
    """Renews an output test every 0.3 s (each lasting 1 s) while the operator reads a prompt."""

    def __init__(self, client, mask: int, value: float) -> None:
        self.client, self.mask, self.value = client, mask, value
        self.error: BaseException | None = None
        self._stop = threading.Event()
        client.output_test(mask, value, 1000)
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self) -> None:
        while not self._stop.wait(0.3):
            try:
                self.client.output_test(self.mask, self.value, 1000)
            except BaseException as exc:  # noqa: BLE001 - reported by end()
                self.error = exc
                return

    def end(self) -> None:
        self._stop.set()
        self._t.join()
        if self.error is not None:
            raise St3mError(f"the output test stopped: {self.error}")


def _while(hold: Callable[[], _Hold], prompt: str) -> None:
    h = hold()
    try:
        _ask(prompt)
    finally:
        h.end()


# --------------------------------------------------------------------------- params


@params_app.command("get")
def params_get(
    port: PortOpt,
    name: Annotated[str | None, typer.Argument(help="One parameter (default: all of them).")] = None,
    timeout: TimeoutOpt = 2.0,
) -> None:
    """Print the vehicle's parameters (name = value)."""
    with _client(port, timeout) as c:
        values = {name: c.value(name)} if name else c.get_all()
        for k, v in values.items():
            typer.echo(f"{k} = {_show(v)}")
        if c.unsaved:
            typer.echo("note: some live values are not stored in the EEPROM yet")


@params_app.command("set")
def params_set(
    port: PortOpt,
    name: Annotated[str, typer.Argument(help="Parameter name (st3m setup params get lists them).")],
    value: Annotated[str, typer.Argument(help="New value.")],
    no_store: NoStoreOpt = False,
    timeout: TimeoutOpt = 2.0,
) -> None:
    """Set one parameter (checked by the vehicle) and store it in the EEPROM."""
    try:
        v = float(value)
    except ValueError:
        raise St3mError(f"{name} takes a number, got {value!r}") from None
    with _client(port, timeout) as c:
        old = c.value(name)
        now = c.set(name, v)
        if not no_store:
            c.save()
        typer.echo(f"{name} = {_show(now)} (was {_show(old)}){'' if no_store else ', stored'}")


@params_app.command("diff")
def params_diff(
    port: PortOpt,
    file: Annotated[Path, typer.Argument(help="A parameter file (TOML, [params]).")],
    timeout: TimeoutOpt = 2.0,
) -> None:
    """Print the parameters whose value on the vehicle differs from the file's."""
    from st3m.link.setup import read_param_file

    want = read_param_file(file)
    with _client(port, timeout) as c:
        have = c.get_all()
        unknown = [k for k in want if k not in have]
        if unknown:
            raise St3mError(
                f"{file}: unknown parameter(s) {', '.join(unknown)}; the vehicle has: {', '.join(have)}"
            )
        n = 0
        for k, v in have.items():
            if k in want and _f32(want[k]) != v:
                typer.echo(f"{k}: vehicle {_show(v)}, file {want[k]:g}")
                n += 1
        missing = [k for k in have if k not in want]
        typer.echo(f"{n} differ" + (f"; not in the file: {', '.join(missing)}" if missing else ""))


@params_app.command("save")
def params_save(
    port: PortOpt,
    file: Annotated[Path, typer.Argument(help="Write the vehicle's parameters here (TOML).")],
    timeout: TimeoutOpt = 2.0,
) -> None:
    """Write the vehicle's parameters to a file."""
    from st3m.link.setup import write_param_file

    if file.is_dir():
        raise St3mError(f"{file} is a folder; give a file name, e.g. {file / 'vehicle-params.toml'}")
    with _client(port, timeout) as c:
        values = c.get_all()
    write_param_file(file, values, note=f"read from {port}")
    typer.echo(f"wrote {len(values)} parameters to {file}")


@params_app.command("load")
def params_load(
    port: PortOpt,
    file: Annotated[Path, typer.Argument(help="A parameter file (TOML, [params]).")],
    no_store: NoStoreOpt = False,
    timeout: TimeoutOpt = 2.0,
) -> None:
    """Set the vehicle's parameters from a file (all or none) and store them in the EEPROM."""
    from st3m.link.setup import apply_params, read_param_file

    want = read_param_file(file)  # a malformed file is refused before anything is sent
    with _client(port, timeout) as c:
        changed = apply_params(c, {k: _f32(v) for k, v in want.items()})
        if not no_store:
            c.save()
    typer.echo(f"loaded {file}: {len(changed)} changed{'' if no_store else ', stored'}")


# --------------------------------------------------------------------------- outputs


@setup_app.command("motors")
def motors(
    port: PortOpt,
    throttle: Annotated[
        float, typer.Option("--throttle", help="Throttle of the test, fraction (0..0.5].")
    ] = 0.1,
    seconds: Annotated[float, typer.Option("--seconds", help="How long each motor spins, s (0..5].")] = 2.0,
    motor: Annotated[int | None, typer.Option("--motor", help="Only this ESC (1..3).")] = None,
    timeout: TimeoutOpt = 2.0,
) -> None:
    """Spin each ESC in turn at a chosen throttle for a few seconds (props off): order and direction."""
    from st3m.link.setup import esc_mask

    if not (math.isfinite(throttle) and 0.0 < throttle <= 0.5):
        raise St3mError(f"--throttle takes a fraction in (0, 0.5], got {throttle:g}")
    if not (math.isfinite(seconds) and 0.0 < seconds <= 5.0):
        raise St3mError(f"--seconds takes (0, 5] s, got {seconds:g}")
    motors_ = [motor] if motor is not None else [1, 2, 3]
    for m in motors_:
        esc_mask(m)
    typer.echo(
        f"motors: spins ESC {', '.join(map(str, motors_))} one at a time at throttle {throttle:g} for "
        f"{seconds:g} s (OUTPUT_TEST over USB; the vehicle stops it by itself)."
    )
    with _client(port, timeout) as c:
        _props_off()
        for m in motors_:
            if not _yes(f"Spin motor {m} at throttle {throttle:g} for {seconds:g} s?"):
                typer.echo(f"motor {m}: skipped")
                continue
            c.output_test(esc_mask(m), throttle, int(round(seconds * 1000)))
            typer.echo(f"motor {m}: spinning")
            time.sleep(seconds)
            c.stop()
            typer.echo(f"motor {m}: stopped")


@setup_app.command("esc")
def esc(port: PortOpt, timeout: TimeoutOpt = 2.0) -> None:
    """ESC range calibration: full throttle while the ESCs power up, then zero (props off)."""
    with _client(port, timeout) as c:
        hi, lo = c.value("esc_max_us"), c.value("esc_min_us")
        typer.echo(
            f"esc: teaches the ESCs the range {lo:g}..{hi:g} us (esc_min_us..esc_max_us): all ESC outputs "
            "go to full throttle while you power the ESCs, then to zero."
        )
        _props_off()
        _ask("Disconnect the ESCs' battery, then press Enter: ")
        _while(
            lambda: _Hold(c, 0x07, 1.0),
            f"Outputs at full throttle ({hi:g} us). Connect the battery, wait for the ESCs' beeps, "
            "then press Enter: ",
        )
        _while(
            lambda: _Hold(c, 0x07, 0.0),
            f"Outputs at zero throttle ({lo:g} us). Wait for the confirmation beeps, then press Enter: ",
        )
        c.stop()
        typer.echo(f"esc: calibrated to {lo:g}..{hi:g} us; outputs idle")


@setup_app.command("servos")
def servos(port: PortOpt, timeout: TimeoutOpt = 2.0) -> None:
    """Tilt servo centre and travel, interactively: move each servo, keep pulses as centre / min / max."""
    from st3m.link.setup import apply_params, servo_mask

    with _client(port, timeout) as c:
        new: dict[str, float] = {}
        for k in (1, 2):
            names = {w: f"servo_{w}_us_{k}" for w in ("center", "min", "max")}
            cur = {w: c.value(n) for w, n in names.items()}
            typer.echo(
                f"servo {k}: centre {cur['center']:g} us, travel {cur['min']:g}..{cur['max']:g} us. "
                "Type a pulse in us (500..2500) to move it there for 5 s; 'centre', 'min' or 'max' "
                "keeps the last pulse as that; 'next' when done."
            )
            last: float | None = None
            while True:
                a = _ask(f"servo {k}> ").lower()
                if a in ("next", ""):
                    break
                if a in ("centre", "center", "min", "max"):
                    if last is None:
                        typer.echo("move the servo first (type a pulse)")
                        continue
                    new[names["center" if a.startswith("cent") else a]] = last
                    typer.echo(f"servo {k}: {a} = {last:g} us")
                    continue
                try:
                    v = float(a)
                except ValueError:
                    typer.echo(f"not a pulse or a command: {a!r}")
                    continue
                if not (math.isfinite(v) and 500.0 <= v <= 2500.0):
                    typer.echo(f"a servo pulse is 500..2500 us, got {v:g}")
                    continue
                c.output_test(servo_mask(k), v, 5000)
                last = v
        c.stop()
        if not new:
            typer.echo("servos: nothing changed")
            return
        changed = apply_params(c, new)
        typer.echo("servos: " + ", ".join(f"{n} = {new[n]:g}" for n in changed))
        if _yes("Store in the EEPROM?"):
            c.save()
            typer.echo("servos: stored")
        else:
            typer.echo("servos: live until power-off (not stored)")


# --------------------------------------------------------------------------- IMU


@setup_app.command("imu")
def imu(
    port: PortOpt,
    link: Annotated[str, typer.Option("--link", help="The link port the vehicle's TELEMETRY arrives on.")],
    samples: Annotated[int, typer.Option("--samples", help="TELEMETRY samples averaged per position.")] = 100,
    timeout: TimeoutOpt = 2.0,
) -> None:
    """Accelerometer six-position calibration (the gyro bias is measured at every power-on, still)."""
    from st3m.link.accel_cal import POSITIONS, six_position
    from st3m.link.port import LinkPort
    from st3m.link.setup import apply_params

    if not 10 <= samples <= 10000:
        raise St3mError(f"--samples takes 10..10000, got {samples}")
    typer.echo(
        "imu: the gyro bias is measured by the vehicle at every power-on, while it is still (0.5 s); "
        "nothing to do for it. The accelerometer is calibrated in six positions: hold the vehicle "
        "still in each; nothing spins."
    )
    lp = LinkPort(link)
    lp.open()
    try:
        with _client(port, timeout) as c:
            zero = {f"accel_bias_{a}": 0.0 for a in "xyz"} | {f"accel_scale_{a}": 1.0 for a in "xyz"}
            before = {k: c.value(k) for k in zero}
            apply_params(c, zero)  # the telemetry then reads the raw (mapped) accelerometer
            try:
                bias, scale = _six_positions(lp, link, samples, POSITIONS, six_position)
            except BaseException:
                apply_params(c, before)  # nothing lost: the old calibration is back
                raise
            cal = {f"accel_bias_{a}": bias[k] for k, a in enumerate("xyz")}
            cal |= {f"accel_scale_{a}": scale[k] for k, a in enumerate("xyz")}
            apply_params(c, {k: _f32(v) for k, v in cal.items()})
            typer.echo(
                "imu: bias ("
                + ", ".join(f"{b:.3f}" for b in bias)
                + ") m/s^2, scale ("
                + ", ".join(f"{s:.4f}" for s in scale)
                + ")"
            )
            if _yes("Store in the EEPROM?"):
                c.save()
                typer.echo("imu: stored")
    finally:
        lp.close()


def _six_positions(lp, link: str, samples: int, positions, solve) -> tuple:
    """Ask for each position, average ``samples`` TELEMETRY accelerometer readings, solve."""
    from st3m.protocol import Decoder, Telemetry

    means = []
    for i, (what, _axis, _sign) in enumerate(positions):
        _ask(f"position {i + 1}/6: put the vehicle {what}, hold it still, press Enter: ")
        dec, got, acc = Decoder(), 0, [0.0, 0.0, 0.0]
        lp.read()  # what arrived before the vehicle was in place
        deadline = time.monotonic() + max(5.0, samples * 0.05)
        while got < samples:
            if time.monotonic() > deadline:
                raise St3mError(
                    f"no TELEMETRY on {link} for {samples} samples: is it the vehicle's link port?"
                )
            if lp.wait_readable(0.05):
                for d in dec.feed(lp.read()):
                    if isinstance(d.message, Telemetry) and got < samples:
                        acc = [s + v for s, v in zip(acc, d.message.accel, strict=True)]
                        got += 1
        means.append(tuple(v / got for v in acc))
        typer.echo(
            f"position {i + 1}/6: {got} samples, mean ({', '.join(f'{v:.3f}' for v in means[-1])}) m/s^2"
        )
    return solve(means)


def register(app: typer.Typer) -> None:
    app.add_typer(setup_app, name="setup")
