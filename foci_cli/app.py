"""Entry point of the `foci` command. Each module in `foci_cli.commands` attaches core's commands;
plugins add theirs through the `foci_register_commands` hook."""

from __future__ import annotations

import importlib
import os
import pkgutil
import sys

import typer

import foci_core
from foci_core.cli import FociTyper, warn

from . import commands

app = FociTyper(help="Foci: interaction-centric manipulation policies from one demonstration.")


def _version(value: bool) -> None:
    if value:
        typer.echo(f"foci {foci_core.__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool | None = typer.Option(
        None, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
    debug: bool = typer.Option(False, "--debug", help="Show the traceback of a plugin's fault (or set FOCI_DEBUG=1)."),
) -> None:
    """Foci: interaction-centric manipulation policies from one demonstration."""
    if debug:
        os.environ["FOCI_DEBUG"] = "1"


for _info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
    importlib.import_module(f"{commands.__name__}.{_info.name}").attach(app)


def _command_name(info) -> str:
    name = getattr(info, "name", None)
    callback = getattr(info, "callback", None)
    return name or (callback.__name__.replace("_", "-") if callback else "")


def attach_plugin_commands(target: typer.Typer) -> None:
    """Each plugin's commands, through `foci_register_commands`. A plugin whose hook raises, or
    that takes a command name already used, is set aside (`foci plugins` names it); the others
    still attach."""
    from foci_core.plugins.registry import get_registry

    registry = get_registry()
    for info in registry.implementing("foci_register_commands"):
        commands_before, groups_before = list(target.registered_commands), list(target.registered_groups)
        taken = {_command_name(c) for c in [*commands_before, *groups_before]}
        ok, _ = registry.call_plugin(info, "foci_register_commands", app=target)
        added = [*target.registered_commands[len(commands_before) :], *target.registered_groups[len(groups_before) :]]
        clashes = [_command_name(c) for c in added if _command_name(c) in taken]
        if ok and not clashes:
            continue
        target.registered_commands[:] = commands_before
        target.registered_groups[:] = groups_before
        if clashes:
            registry.set_aside(info, f"{info.source} adds the command '{clashes[0]}', which foci already has")


attach_plugin_commands(app)


def main() -> None:
    from foci_core.plugins.registry import get_registry
    from foci_core.running import interrupts

    interrupts.install()  # Ctrl-C and SIGTERM stop the whole command, workers included
    command = next((a for a in sys.argv[1:] if not a.startswith("-")), None)
    for name in get_registry().unknown_selected:
        warn(
            f"FOCI_PLUGINS names '{name}', which no installed plugin is called; installed: "
            f"{', '.join(sorted(get_registry().entry_point_names)) or 'none'}"
        )
    for info in get_registry().broken if command != "plugins" else []:  # `foci plugins` lists them
        warn(
            f"{info.error}; its parts and commands are missing (FOCI_PLUGINS=no:{info.name.split(' ')[0]} "
            "skips it; `foci plugins` lists what loaded)"
        )
    app()
