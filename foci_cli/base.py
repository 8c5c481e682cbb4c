"""The typer app class every command module uses: user errors become one line and exit code 2."""

from __future__ import annotations

import functools
from typing import Any, Callable

import typer

from foci_core.errors import FociError

from .console import fail


def _user_errors(func: Callable) -> Callable:
    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any):
        try:
            return func(*args, **kwargs)
        except FociError as exc:
            fail(str(exc), exc.exit_code)
        except KeyboardInterrupt:
            fail("interrupted; what was written so far is kept, run the same command to resume", 130)

    return wrapper


class FociTyper(typer.Typer):
    """typer.Typer whose commands turn FociError into a one-line message (no traceback)."""

    def __init__(self, **kwargs: Any):
        kwargs.setdefault("no_args_is_help", True)
        kwargs.setdefault("pretty_exceptions_enable", False)
        kwargs.setdefault("add_completion", False)
        super().__init__(**kwargs)

    def command(self, *args: Any, **kwargs: Any):
        decorator = super().command(*args, **kwargs)

        def register(func: Callable) -> Callable:
            decorator(_user_errors(func))
            return func

        return register
