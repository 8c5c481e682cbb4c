"""`foci demos export|import`: demo files to and from LeRobot datasets (foci_core.data.lerobot_format)."""

from __future__ import annotations

import shutil
from pathlib import Path

import typer

from foci_core.cli import print_json, say


def _instruction(task: str) -> str:
    """The task's description as the episode's task text, where the task is installed."""
    from foci_core.errors import FociError
    from foci_core.plugins.registry import get_registry

    try:
        return get_registry().task(task).spec.description or task
    except FociError:
        return task


def attach(demos: typer.Typer) -> None:
    @demos.command("export")
    def export(
        demo_file: Path = typer.Argument(..., help="Demo file (.h5)."),
        fmt: str = typer.Option("lerobot", "--format", help="Dataset format: lerobot (LeRobot's v3.0 layout)."),
        out: Path = typer.Option(..., "--out", "-o", help="New folder for the dataset."),
        fps: int | None = typer.Option(
            None, "--fps", min=1, max=1000, help="Frames per second (default: the demos' controller rate)."
        ),
        as_json: bool = typer.Option(False, "--json", help="Print the dataset's info as JSON."),
    ) -> None:
        """Write the demos as a LeRobot dataset: the camera's colour as video, depth, joint
        positions + TCP pose + gripper as observation.state, the controller's actions, the task."""
        from foci_core.data.demofile import DemoFile
        from foci_core.data.lerobot_format import export_lerobot
        from foci_core.errors import FociError

        if fmt != "lerobot":
            raise FociError(f"--format {fmt!r}: accepted: lerobot")
        with DemoFile(demo_file) as f:
            task = str(f.attrs.get("task", ""))
        info = export_lerobot(demo_file, out, instruction=_instruction(task))
        if as_json:
            print_json(info)
        else:
            say(f"wrote {info['total_episodes']} episodes, {info['total_frames']} frames at {info['fps']} fps to {out}")

    @demos.command("import")
    def import_(
        root: Path = typer.Argument(..., help="LeRobot dataset folder (with meta/info.json)."),
        out: Path = typer.Option(..., "--out", "-o", help="Demo file (.h5) to write."),
    ) -> None:
        """Read a LeRobot dataset Foci exported back into a demo file; a dataset from elsewhere
        is refused in one line naming what it lacks."""
        from foci_core.data.lerobot_format import import_lerobot
        from foci_core.errors import FociError
        from foci_core.files import check_output_file

        check_output_file(out, "--out", suffixes=(".h5", ".hdf5"))
        if out.exists():
            raise FociError(f"--out {out} exists; choose another file")
        sidecar, demos = import_lerobot(root)
        shutil.copyfile(sidecar, out)  # the record the parquet columns were checked against, as recorded
        if sidecar.with_suffix(".json").is_file():
            shutil.copyfile(sidecar.with_suffix(".json"), out.with_suffix(".json"))
        say(f"wrote {len(demos)} demos to {out}")
