"""The command line's building blocks, public for plugins that add commands
(`foci_register_commands`): the typer app class whose commands turn every user mistake into one
line (`FociTyper`), and the output helpers (rich tables for people, JSON for scripts, one-line
errors). The `foci` command itself (`foci_cli`) is built from these."""

from .app_base import NOT_RESUMABLE, FociGroup, FociTyper, debugging, os_error_line
from .console import (
    console,
    err_console,
    fail,
    line,
    natural_width,
    one_line,
    print_json,
    print_table,
    progress_bar,
    say,
    styled,
    warn,
)

__all__ = [
    "NOT_RESUMABLE",
    "FociGroup",
    "FociTyper",
    "console",
    "debugging",
    "err_console",
    "fail",
    "line",
    "natural_width",
    "one_line",
    "os_error_line",
    "print_json",
    "print_table",
    "progress_bar",
    "say",
    "styled",
    "warn",
]
