"""The typer app class every command module uses: every user mistake becomes one line on stderr
and exit code 2, whether the command's code found it (FociError), the operating system refused
a file (OSError), or the command line itself is wrong (click's usage errors). `FOCI_DEBUG=1`
shows the traceback behind any of them. Anything else a plugin's code raises is named as that
plugin's fault in one line (exit code 1)."""

from __future__ import annotations

import functools
import os
import signal
from collections.abc import Callable, Sequence
from typing import Any

import typer
from typer.core import TyperGroup

try:  # typer vendors click (typer._click) since 0.24; before, it raised click's own exceptions
    from typer._click import exceptions as click_errors
except ImportError:  # pragma: no cover
    from click import exceptions as click_errors  # type: ignore[no-redef]

from foci_core.errors import FociError, PluginFault
from foci_core.files import damaged_file, environment_fault
from foci_core.plugins import registry as registry_module
from foci_core.running import interrupts
from foci_core.running.runfolder import release_run_folders

from .console import fail

# What Ctrl-C leaves behind, for commands that write nothing resumable: every file is written
# under a temporary name and renamed when complete.
NOT_RESUMABLE = "interrupted; nothing was left half-written"


def debugging() -> bool:
    return os.environ.get("FOCI_DEBUG", "").strip() not in ("", "0")


def _plugin_fault(exc: BaseException) -> None:
    """A plugin's code raised: one line naming the part and its distribution (the traceback
    under --debug / FOCI_DEBUG=1); an error outside any plugin is Foci's own and keeps it."""

    environment = environment_fault(exc)
    if environment is not None and not debugging():  # the machine's, not the plugin's nor the user's
        fail(
            f"{environment}; a fault of this machine's resources, not of a plugin or of your input "
            f"({registry_module.DEBUG_HINT})",
            2,
        )
    loaded = registry_module._CACHED
    who = loaded.blame(exc) if loaded is not None else None
    if who is None or debugging():
        raise exc
    text = str(exc).strip().splitlines()
    if damaged_file(exc):  # the plugin read a file that is not what it wrote: the input's fault
        fail(
            f"{who} could not read a file it was given: {type(exc).__name__}{': ' + text[0] if text else ''}; "
            f"the file is damaged or not the plugin's (a fault of the input, not of the plugin; "
            f"{registry_module.DEBUG_HINT})",
            2,
        )
    fail(
        f"{who} failed: {type(exc).__name__}{': ' + text[0] if text else ''}; a fault of that plugin, "
        f"not of your input ({registry_module.DEBUG_HINT})",
        1,
    )


def os_error_line(exc: OSError) -> str:
    """'PATH: No space left on device' rather than '[Errno 28] ...' and a traceback."""
    reason = exc.strerror or str(exc) or type(exc).__name__
    paths = [p for p in (exc.filename, exc.filename2) if p]
    return f"{' -> '.join(map(str, paths))}: {reason}" if paths else reason


def _stopped(interrupted: str, exc: BaseException | None = None) -> None:
    """Ctrl-C (exit 130) or SIGTERM (exit 143): one line saying what was kept."""

    terminated = isinstance(exc, interrupts.Terminated) or interrupts.received() == signal.SIGTERM
    fail(
        ("terminated" + interrupted.removeprefix("interrupted")) if terminated else interrupted,
        143 if terminated else 130,
    )


def _plugin_exit(exc: SystemExit) -> None:
    """A plugin's code called sys.exit: named, instead of ending the command without a word."""

    loaded = registry_module._CACHED
    who = loaded.blame(exc) if loaded is not None else None
    if who is None or debugging() or exc.code in (0, None):  # a plugin command may end itself
        raise exc
    fail(
        f"{who} called sys.exit({exc.code!r}); a fault of that plugin, not of your input "
        f"({registry_module.DEBUG_HINT})",
        1,
    )


def _filled(text: str, arguments: dict[str, Any]) -> str:
    """`text` with the command's arguments in its `{name}` fields (`{out}.partial/`: the folder
    itself, not a placeholder); as written where it names one the command has not."""
    try:
        return text.format(**arguments)
    except (KeyError, IndexError, ValueError):
        return text


def _user_errors(func: Callable, interrupted: str) -> Callable:
    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any):
        try:
            result = func(*args, **kwargs)
            interrupts.raise_if_interrupted()  # a signal whose exception a destructor swallowed
            return result
        except PluginFault as exc:
            if debugging():
                raise
            fail(
                f"{exc}; a fault of that plugin, not of your input (--debug or FOCI_DEBUG=1 shows the traceback)",
                exc.exit_code,
            )
        except FociError as exc:
            if debugging():
                raise
            fail(str(exc), exc.exit_code)
        except OSError as exc:  # a file the system refuses (full disk, permissions): the user's to fix
            if debugging():
                raise
            fail(os_error_line(exc))
        except KeyboardInterrupt as exc:
            _stopped(_filled(interrupted, kwargs), exc)
        except SystemExit as exc:
            _plugin_exit(exc)
        except Exception as exc:  # noqa: BLE001 (a plugin's bug, or Foci's)
            _plugin_fault(exc)
        finally:
            release_run_folders()  # the command's folders are free for the next one

    return wrapper


def _usage_line(exc: Any) -> str:
    message = exc.format_message()
    ctx = getattr(exc, "ctx", None)
    if isinstance(exc, click_errors.UsageError) and ctx is not None:
        return f"{ctx.command_path}: {message} (see {ctx.command_path} --help)"
    return message


class FociGroup(TyperGroup):
    """The root command group: click's usage errors (a missing option, a value out of range)
    become one line like every other mistake, instead of a usage box."""

    def main(
        self,
        args: Sequence[str] | None = None,
        prog_name: str | None = None,
        complete_var: str | None = None,
        standalone_mode: bool = True,
        windows_expand_args: bool = True,
        **extra: Any,
    ) -> Any:
        try:
            code = super().main(
                args=args,
                prog_name=prog_name,
                complete_var=complete_var,
                standalone_mode=False,
                windows_expand_args=windows_expand_args,
                **extra,
            )
        except click_errors.NoArgsIsHelpError as exc:  # `foci recipe` alone: its help
            exc.show()
            code = exc.exit_code
        except click_errors.ClickException as exc:
            if debugging():
                raise
            fail(_usage_line(exc), exc.exit_code)
        except typer.Abort:
            fail("aborted", 1)
        if not standalone_mode:
            return code
        raise SystemExit(code if isinstance(code, int) else 0)


class FociTyper(typer.Typer):
    """typer.Typer whose commands turn user errors into a one-line message (no traceback).

    `command(..., interrupted="...")` says what Ctrl-C leaves behind (default: nothing
    half-written), with the command's arguments in its `{name}` fields; a resumable command
    says that running it again resumes."""

    def __init__(self, **kwargs: Any):
        kwargs.setdefault("no_args_is_help", True)
        kwargs.setdefault("pretty_exceptions_enable", False)
        kwargs.setdefault("add_completion", False)
        kwargs.setdefault("cls", FociGroup)
        super().__init__(**kwargs)

    def command(self, *args: Any, interrupted: str = NOT_RESUMABLE, **kwargs: Any):
        decorator = super().command(*args, **kwargs)

        def register(func: Callable) -> Callable:
            decorator(_user_errors(func, interrupted))
            return func

        return register
