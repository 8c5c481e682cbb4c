"""Shared output helpers: rich tables for people, JSON for scripts, one-line errors."""

from __future__ import annotations

import json
import sys
from typing import Any, Iterable, Sequence

from rich.console import Console
from rich.markup import escape
from rich.table import Table
from rich.text import Text

console = Console()
err_console = Console(stderr=True)


def print_json(data: Any) -> None:
    """Plain JSON on stdout (no rich markup, so it pipes into jq)."""
    sys.stdout.write(json.dumps(data, indent=2, default=str) + "\n")


def print_table(title: str, columns: Sequence[str], rows: Iterable[Sequence[Any]]) -> None:
    table = Table(title=title, title_justify="left")
    for i, c in enumerate(columns):
        # the first columns (names) stay whole; the others wrap in what is left
        table.add_column(c, no_wrap=i < 2, ratio=2 if i == len(columns) - 1 else None)
    for r in rows:
        # cell text is data, not markup: "[v, w, d]" must print as written; pass a rich Text to style
        table.add_row(*[v if isinstance(v, Text) else escape("" if v is None else str(v)) for v in r])
    console.print(table)


def fail(message: str, code: int = 2) -> None:
    """Print one line to stderr and exit; for user mistakes, never a traceback."""
    err_console.print(f"[bold red]error:[/bold red] {message}", highlight=False, soft_wrap=True)
    raise SystemExit(code)
