"""Registers this package's parts with Foci (entry point `segmentation` in the group `foci`).

Only light modules (configs) are imported here; implementations load when a part is built, and
the commands module (typer only) when the CLI starts.
"""

from foci_core import hookimpl

from .config import FixedConfig, PeltConfig, WholeSubtaskConfig

_SEGMENTERS = "foci_segmentation.segmenters"


@hookimpl
def foci_register_segmenter(register):
    register(
        "pelt",
        f"{_SEGMENTERS}:PeltSegmenter",
        config=PeltConfig,
        aliases={"auto": {}},
        summary="Interaction onset = last PELT (RBF kernel) change point of (v, w, d) before t_g",
    )
    register(
        "fixed",
        f"{_SEGMENTERS}:FixedSegmenter",
        config=FixedConfig,
        aliases={"fixed10": {"frames": 10}, "fixed15": {"frames": 15}, "fixed20": {"frames": 20}},
        summary="The last N frames before each subtask's end",
    )
    register(
        "none",
        f"{_SEGMENTERS}:WholeSubtaskSegmenter",
        config=WholeSubtaskConfig,
        summary="No segmentation: the whole subtask, from the previous subtask's end",
    )


@hookimpl
def foci_register_commands(app):
    from .commands import attach

    attach(app)


@hookimpl
def foci_doctor_checks(probe_devices):
    from foci_core.plugins.doctor import package_check

    return [package_check("ruptures", "ruptures", "ruptures")]


@hookimpl
def foci_run_versions():
    from foci_core.plugins.doctor import versions_of

    return versions_of(["ruptures"])
