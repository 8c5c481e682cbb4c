"""`foci segment FILE`: cut each demo of a demo file into interaction segments."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from ..console import console, print_json, print_table


def attach(app: typer.Typer) -> None:
    @app.command("segment")
    def segment(
        file: Path = typer.Argument(..., help="Demo file (HDF5, as written by `foci demos`)."),
        segmenter: str = typer.Option("pelt", "--segmenter", "-s",
                                      help="Segmenter name or alias: pelt, fixed10/15/20, none, ..."),
        settings: Optional[List[str]] = typer.Option(None, "--set",
                                                     help="Segmenter parameter key=value (repeatable)."),
        demo: Optional[int] = typer.Option(None, "--demo", help="Only the demo at this position in the file."),
        plot: Optional[Path] = typer.Option(None, "--plot",
                                            help="Write the segmentation figure of the first demo here (PNG)."),
        as_json: bool = typer.Option(False, "--json", help="Print JSON."),
    ) -> None:
        """Interaction segments (t_s to t_g) and change points of every subtask of every demo."""
        from foci_core.errors import FociError
        from foci_segmentation.cli_support import build_segmenter, read_demo_file, segmenter_params, task_of

        from foci_core.files import atomic_output, check_output_file

        if plot is not None:
            check_output_file(plot, "--plot", suffixes=(".png",))
        demos = read_demo_file(file)
        if demo is not None:
            if not 0 <= demo < len(demos):
                raise FociError(f"--demo {demo}: {file} holds demos 0..{len(demos) - 1}")
            demos = [demos[demo]]
        part = build_segmenter(segmenter, settings or [])
        records = []
        for d in demos:
            task = task_of(d.task)
            records.append((d, task, part.segment(d, task)))
        if plot is not None:
            from foci_segmentation.plotting import plot_segmentation

            d, task, segs = records[0]
            with atomic_output(plot) as tmp:
                plot_segmentation(d, task, segs, tmp)
        if as_json:
            print_json({"file": str(file), "segmenter": segmenter, "params": segmenter_params(part),
                        "demos": [{"task": d.task, "seed": int(d.seed), "length": d.length,
                                   "segments": [s.to_dict() for s in segs]} for d, _, segs in records],
                        "plot": str(plot) if plot else None})
            return
        rows = []
        for d, _, segs in records:
            for s in segs:
                rows.append([d.task, d.seed, s.subtask_index, s.kind.value, f"{s.source} → {s.target}",
                             s.t_start, s.t_goal, s.length, ", ".join(map(str, s.change_points)) or "-"])
        print_table(f"Interaction segments ({segmenter}) of {file}",
                    ["task", "seed", "#", "kind", "source → target", "t_s", "t_g", "length", "change points"], rows)
        if plot is not None:
            d = records[0][0]
            console.print(f"plot of {d.task} seed {d.seed} written to {plot}", highlight=False)
