"""Entry point of the `foci` command. Each module in `foci_cli.commands` attaches its commands."""

from __future__ import annotations

import importlib
import pkgutil
from typing import Optional

import typer

import foci_core

from . import commands
from .base import FociTyper

app = FociTyper(help="Foci: interaction-centric manipulation policies from one demonstration.")


def _version(value: bool) -> None:
    if value:
        typer.echo(f"foci {foci_core.__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Optional[bool] = typer.Option(None, "--version", callback=_version, is_eager=True,
                                           help="Print the version and exit."),
) -> None:
    """Foci: interaction-centric manipulation policies from one demonstration."""


for _info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
    importlib.import_module(f"{commands.__name__}.{_info.name}").attach(app)


def main() -> None:
    app()
