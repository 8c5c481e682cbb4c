"""Shared output helpers: rich tables for people, JSON for scripts, one-line errors.

Everything Foci prints holds user data (paths, recipe keys and values, task names, HDF5
attributes), so the consoles interpret no rich markup at all: "[/red]" in a value prints as
written instead of crashing the command or vanishing. Styling is explicit, through `styled`.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Sequence
from typing import Any

from rich.console import Console
from rich.measure import Measurement
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table
from rich.text import Text

from foci_core.files import json_text

console = Console(markup=False)
err_console = Console(stderr=True, markup=False)


def progress_bar(console: Console, field: str = "status", **options: Any) -> Progress:
    """The bar every long stage shows: what it does, done of total, the time so far, and a
    text field (`field`) the stage updates; the texts are shown literally (no markup)."""
    return Progress(
        TextColumn("{task.description}", style="bold", markup=False),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn(f"{{task.fields[{field}]}}", markup=False),
        console=console,
        **options,
    )


def styled(text: Any, style: str = "") -> Text:
    """`text` shown literally, in `style` (e.g. "green", "bold red")."""
    return Text(str(text), style=style)


def line(*pieces: Any) -> Text:
    """One line joined from plain strings and `styled` pieces; no markup is interpreted."""
    out = Text()
    for piece in pieces:
        out.append(piece if isinstance(piece, Text) else Text(str(piece)))
    return out


def say(*pieces: Any) -> None:
    console.print(line(*pieces), highlight=False, soft_wrap=True)


def print_json(data: Any) -> None:
    """Plain JSON on stdout (no rich markup, so it pipes into jq)."""

    sys.stdout.write(json_text(data) + "\n")  # strict JSON: no NaN, which jq and browsers refuse


def print_table(title: str, columns: Sequence[str], rows: Iterable[Sequence[Any]]) -> None:
    table = Table(title=Text(title), title_justify="left")
    for i, c in enumerate(columns):
        # the first columns (names) stay whole; the others wrap in what is left
        table.add_column(Text(c), no_wrap=i < 2, ratio=2 if i == len(columns) - 1 else None)
    for r in rows:
        # cell text is data, not markup: "[v, w, d]" must print as written; pass a rich Text to style
        table.add_row(*[v if isinstance(v, Text) else Text("" if v is None else str(v)) for v in r])
    width = natural_width(console, table)
    if width is None:
        console.print(table)
        return
    kept = console.width  # rich caps a print's width at its console's: widen it for this table
    console.width = width
    try:
        console.print(table)
    finally:
        console.width = kept


def natural_width(target: Console, table: Table) -> int | None:
    """The width to draw `table` at: None on a terminal (cells wrap to fit it); piped or
    redirected, the table's own width, so no column is shrunk to rich's 80-column default and
    no cell is cut (a file or `grep` has no edge to fit)."""
    if target.is_terminal:
        return None
    natural = Measurement.get(target, target.options.update(width=10_000), table).maximum
    return max(natural, target.width)


def one_line(message: str) -> str:
    """The message on one line: a user error never spans several (multi-line causes are joined)."""
    parts = [p.strip() for p in str(message).splitlines() if p.strip()]
    return "; ".join(parts) if parts else "unknown error"


def warn(message: str) -> None:
    """One line to stderr; the command goes on."""
    err_console.print(line(styled("warning:", "yellow"), " ", one_line(message)), highlight=False, soft_wrap=True)


def fail(message: str, code: int = 2) -> None:
    """Print one line to stderr and exit; for user mistakes, never a traceback."""
    err_console.print(line(styled("error:", "bold red"), " ", one_line(message)), highlight=False, soft_wrap=True)
    raise SystemExit(code)
