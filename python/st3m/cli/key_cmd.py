"""``st3m key``: make a link key, print its id, provision a vehicle over USB or clear its key."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from st3m.protocol.keys import key_id, new_key, read_key_file, write_key_file

__all__ = ["key_app", "register"]

key_app = typer.Typer(help="Link keys for authenticated commands (SPEC.md, 'Authenticated frames').")

KeyFileArg = Annotated[Path, typer.Argument(help="Key file (64 hex characters, mode 0600).")]


@key_app.command("new")
def new(
    out: Annotated[Path, typer.Option("--out", help="Write the new key here (must not exist).")],
) -> None:
    """Make a fresh random 32-byte key, write it with mode 0600, print its id."""
    key = new_key()
    write_key_file(out, key)
    typer.echo(f"wrote key {key_id(key)} to {out}")


@key_app.command("id")
def id_(key_file: KeyFileArg) -> None:
    """Print the key's id: the first 4 bytes of SHA-256(key), hex."""
    typer.echo(key_id(read_key_file(key_file)))


@key_app.command("provision")
def provision_cmd(
    key_file: KeyFileArg,
    port: Annotated[str, typer.Option("--port", help="The vehicle's USB serial port, e.g. /dev/ttyACM0.")],
    timeout: Annotated[float, typer.Option("--timeout", help="Wait this long for the answer, s.")] = 3.0,
) -> None:
    """Store the key in the vehicle (KEY_SET over USB, disarmed) and check the id it answers with."""
    from st3m.link.port import LinkPort
    from st3m.link.provision import provision

    key = read_key_file(key_file)
    p = LinkPort(port)
    p.open()
    try:
        got = provision(p, key, timeout_s=timeout, where=f" on {port}")
    finally:
        p.close()
    typer.echo(f"provisioned: the vehicle on {port} holds key {got}")


@key_app.command("clear")
def clear_cmd(
    port: Annotated[str, typer.Option("--port", help="The vehicle's USB serial port, e.g. /dev/ttyACM0.")],
    timeout: Annotated[float, typer.Option("--timeout", help="Wait this long for the answer, s.")] = 3.0,
) -> None:
    """Erase the vehicle's key (KEY_CLEAR over USB, disarmed): its link is unauthenticated again."""
    from st3m.link.port import LinkPort
    from st3m.link.provision import clear

    p = LinkPort(port)
    p.open()
    try:
        clear(p, timeout_s=timeout, where=f" on {port}")
    finally:
        p.close()
    typer.echo(f"cleared: the vehicle on {port} holds no key; its link is unauthenticated")


def register(app: typer.Typer) -> None:
    app.add_typer(key_app, name="key")
