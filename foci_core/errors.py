"""User-facing errors. The CLI prints their message on one line and exits with code 2."""

from __future__ import annotations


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
