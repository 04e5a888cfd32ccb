"""The ``st3m`` command.

Each subcommand lives in its own module under ``st3m.cli`` and exposes
``register(app)``; this file only wires them together and turns
:class:`~st3m.errors.St3mError` into a clear message and exit code 2.
Heavy imports (torch, stable-baselines3) happen inside the commands that need
them, so ``st3m --help`` and the ground-station commands start fast.
"""

from __future__ import annotations

import importlib
import sys
import warnings

import typer

from st3m.errors import St3mError, St3mWarning

__all__ = ["app", "main"]


def _flags_take_no_value() -> None:
    """Show on/off flags as flags: typer's rich help prints a type for every option, ``--yes <bool>``
    and even ``--help <bool>``, as if they took a value. One place for every command (and --help)."""
    from typer.core import TyperOption

    shown = TyperOption.display_type_rich
    if getattr(shown, "_st3m_flags", False):
        return

    def display_type_rich(self, ctx):
        return None if self.is_flag else shown(self, ctx)

    display_type_rich._st3m_flags = True  # type: ignore[attr-defined]
    TyperOption.display_type_rich = display_type_rich


_flags_take_no_value()

app = typer.Typer(
    name="st3m",
    help="Smooth Transition Trajectory Tracking for a tri-rotor tilt VTOL: simulate, train, export, fly.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

# One line per command module; each defines register(app).
_COMMAND_MODULES = [
    "st3m.cli.vehicle_cmd",
    "st3m.cli.trim_cmd",
    "st3m.cli.bench_cmd",
    "st3m.cli.train_cmd",
    "st3m.cli.sweep_cmd",
    "st3m.cli.reproduce_cmd",
    "st3m.cli.tune_pid_cmd",
    "st3m.cli.tune_planner_cmd",
    "st3m.cli.tune_sweep_cmd",
    "st3m.cli.eval_cmd",
    "st3m.cli.export_cmd",
    "st3m.cli.simdevice_cmd",
    "st3m.cli.link_cmd",
    "st3m.cli.demo_cmd",
    "st3m.cli.plot_cmd",
    "st3m.cli.firmware_config_cmd",
    "st3m.cli.key_cmd",
    "st3m.cli.setup_cmd",
    "st3m.cli.log_cmd",
]


def _version(value: bool) -> None:
    if value:
        from st3m import __version__

        typer.echo(f"st3m {__version__}")
        raise typer.Exit(0)


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", is_eager=True, callback=_version, help="Print the st3m version and exit."
    ),
) -> None:
    """Smooth Transition Trajectory Tracking for a tri-rotor tilt VTOL: simulate, train, export, fly."""


def _register_all() -> None:
    for name in _COMMAND_MODULES:
        importlib.import_module(name).register(app)


_register_all()


_show_warning = warnings.showwarning


def _show_st3m_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """St3mWarnings print as one ``warning:`` line (no source location); others as Python prints them."""
    if issubclass(category, St3mWarning):
        typer.secho(f"warning: {message}", err=True, fg=typer.colors.YELLOW)
    else:
        _show_warning(message, category, filename, lineno, file, line)


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit code (tests call ``main([...])``)."""
    before, warnings.showwarning = warnings.showwarning, _show_st3m_warning
    try:
        return _run(argv)
    finally:
        warnings.showwarning = before


def _run(argv: list[str] | None) -> int:
    try:
        rc = app(args=argv, standalone_mode=False)  # click returns typer.Exit's code here
    except St3mError as exc:
        typer.secho(f"error: {exc}", err=True, fg=typer.colors.RED)
        return 2
    except typer.Exit as exc:
        return exc.exit_code
    except typer.Abort:
        typer.secho("aborted", err=True)
        return 130
    except SystemExit as exc:  # click usage errors in standalone_mode=False
        return int(exc.code or 0)
    except typer.TyperException as exc:  # usage errors and friends (typer's click)
        show = getattr(exc, "show", None)
        if show is None:
            raise
        show()
        return int(getattr(exc, "exit_code", 2))
    return rc if isinstance(rc, int) else 0


if __name__ == "__main__":
    sys.exit(main())
