"""An example third-party Foci plugin: the `last-fraction` segmenter and the `push-cube` task.

Its parts are registered through the hooks below, exactly as Foci's own plugins register theirs;
the entry point `example` in pyproject.toml is all Foci needs to find them.
"""

from foci_core import hookimpl


@hookimpl
def foci_register_segmenter(register):
    from .segmenter import LastFractionConfig, LastFractionSegmenter

    register(
        "last-fraction", LastFractionSegmenter, config=LastFractionConfig, aliases={"last-half": {"fraction": 0.5}}
    )


@hookimpl
def foci_register_task(register):
    from .push_cube import PUSH_CUBE

    register(PUSH_CUBE, simulator="maniskill")
