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

import typer

from st3m.errors import St3mError

__all__ = ["app", "main"]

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
    "st3m.cli.reproduce_cmd",
    "st3m.cli.tune_pid_cmd",
    "st3m.cli.tune_planner_cmd",
    "st3m.cli.eval_cmd",
    "st3m.cli.export_cmd",
    "st3m.cli.bench_policy_cmd",
    "st3m.cli.bench_protocol_cmd",
    "st3m.cli.simdevice_cmd",
    "st3m.cli.link_cmd",
    "st3m.cli.demo_cmd",
    "st3m.cli.plot_cmd",
    "st3m.cli.bench_link_cmd",
    "st3m.cli.bench_failsafe_cmd",
    "st3m.cli.bench_nav_cmd",
    "st3m.cli.firmware_config_cmd",
]


def _register_all() -> None:
    for name in _COMMAND_MODULES:
        importlib.import_module(name).register(app)


_register_all()


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit code (tests call ``main([...])``)."""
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
