"""`st3m bench` registers its subcommands by name, not as a side effect of which modules were imported."""

from __future__ import annotations

import typer
from typer.main import get_command

from st3m.cli import bench_cmd


def _bench_commands(app: typer.Typer) -> list[str]:
    group = get_command(app).commands["bench"]  # type: ignore[attr-defined]
    return sorted(group.commands)


def test_register_adds_every_bench_subcommand_to_each_app():
    names = ["failsafe", "land", "link", "nav", "onboard", "policy", "protocol", "sim", "source", "train",
             "train-profile"]  # fmt: skip
    for _ in range(2):  # a fresh app each time gets the whole group: no state shared through imports
        app = typer.Typer()
        app.command("noop")(lambda: None)
        bench_cmd.register(app)
        assert _bench_commands(app) == names


def test_the_st3m_app_has_the_bench_group():
    from st3m.cli.main import app

    want = ["failsafe", "land", "link", "nav", "onboard", "policy", "protocol", "sim", "source", "train",
            "train-profile"]  # fmt: skip
    assert _bench_commands(app) == want
