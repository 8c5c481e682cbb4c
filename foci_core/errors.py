"""User-facing errors. The CLI prints their message on one line and exits with code 2."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from pydantic import ValidationError


class FociError(Exception):
    """A mistake the user can fix (bad recipe, unknown name, missing file). No traceback."""

    exit_code = 2


class RecipeError(FociError):
    """A recipe that does not validate; the message names the file, the YAML path and the line."""


class PluginError(FociError):
    """A plugin that cannot be found, loaded or built."""


class MissingStageError(FociError):
    """A pipeline stage whose plugin does not exist (yet)."""


class DataFileError(FociError):
    """A demo, checkpoint or results file that is missing, corrupt or not ours."""


class EnvironmentProblem(FociError):
    """Something about the machine (no Vulkan device, missing package); names the fix."""


def validation_problem(
    exc: ValidationError, accepted_keys: Iterable[str] | None = None, given: Mapping[str, Any] | None = None
) -> tuple[list[Any], str]:
    """The first error of a pydantic ValidationError as (location, one-line message): the one
    formatter behind every config and recipe message. `accepted_keys` are listed for an unknown
    key; `given` (the parameters as passed) supplies the value when pydantic has none to show."""
    err = exc.errors()[0]
    loc = list(err.get("loc", ()))
    kind = err.get("type", "")
    if kind == "extra_forbidden":
        keys = sorted(accepted_keys or [])
        return loc, "unknown key" + (f"; accepted: {', '.join(keys)}" if accepted_keys is not None else "")
    message = str(err.get("msg", "invalid value")).removeprefix("Value error, ")
    if kind == "missing":
        return loc, "missing: this key is required"
    if kind == "value_error":  # our own validators name the value themselves
        return loc, message
    if "input" in err and not isinstance(err["input"], Mapping):
        message += f" (got {err['input']!r})"
    elif given is not None and loc and str(loc[0]) in given:
        message += f" (got {given[str(loc[0])]!r})"
    return loc, message


class PluginFault(FociError):
    """A plugin's own code failed: a part raised, or returned something of the wrong type.

    Not the user's mistake, so the exit code differs (1); the message names the part and its
    distribution, and the CLI shows the traceback under `--debug` / `FOCI_DEBUG=1`.
    """

    exit_code = 1
