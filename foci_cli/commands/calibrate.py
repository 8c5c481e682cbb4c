"""`foci calibrate penalty FILE...`: choose the PELT penalty beta once for all tasks."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from ..base import FociTyper
from ..console import console, err_console, print_json, print_table


def attach(app: typer.Typer) -> None:
    group = FociTyper(help="Calibrate segmentation parameters on development demos.")
    app.add_typer(group, name="calibrate")

    @group.command("penalty")
    def penalty(
        files: List[Path] = typer.Argument(..., help="Demo files (10 or so demos per task)."),
        settings: Optional[List[str]] = typer.Option(None, "--set",
                                                     help="Other pelt parameter key=value (not penalty)."),
        length_term: str = typer.Option("completeness", "--length-term",
                                        help="completeness: score 1 - normalised length; compactness: + length."),
        waypoints: int = typer.Option(50, "--waypoints", min=2, help="Resampled waypoints per segment."),
        plot: Optional[Path] = typer.Option(None, "--plot", help="Write the calibration figure here (PNG)."),
        as_json: bool = typer.Option(False, "--json", help="Print JSON."),
    ) -> None:
        """Sweep beta over 0, 0.1, ..., 1; score variance and interval length per task; lowest mean wins."""
        from rich.progress import Progress

        from foci_core.errors import FociError
        from foci_segmentation.calibration import DEFAULT_BETAS, LENGTH_TERMS, calibrate
        from foci_segmentation.cli_support import build_segmenter, group_by_task, read_demo_file

        if length_term not in LENGTH_TERMS:
            raise FociError(f"--length-term {length_term!r}: accepted: {', '.join(LENGTH_TERMS)}")
        from foci_core.files import atomic_output, check_output_file

        if plot is not None:
            check_output_file(plot, "--plot", suffixes=(".png",))
        base = build_segmenter("pelt", settings or []).config
        groups = []
        for f in files:
            groups.extend(group_by_task(read_demo_file(f), 2, "the penalty calibration (a spread across demos)", f))
        names = [t.name for t, _ in groups]
        if len(set(names)) != len(names):
            raise FociError(f"a task appears in more than one file: {names}; give each task's demos once")
        with Progress(console=err_console, transient=True) as bar:
            job = bar.add_task("segmenting at each beta", total=len(groups) * len(DEFAULT_BETAS))
            result = calibrate(groups, DEFAULT_BETAS, base, waypoints, length_term,
                               progress=lambda: bar.advance(job))
        if plot is not None:
            from foci_segmentation.plotting import plot_calibration

            with atomic_output(plot) as tmp:
                plot_calibration(result, tmp)
        if as_json:
            print_json({"files": [str(f) for f in files], **result, "plot": str(plot) if plot else None})
            return
        rows = []
        for i, beta in enumerate(result["betas"]):
            per_task = [t["sweep"][i] for t in result["tasks"]]
            rows.append([f"{beta:.1f}", f"{result['mean_score'][i]:.3f}",
                         *[f"{r['score']:.2f} ({r['interval_frames']:.0f} fr)" for r in per_task],
                         "◀ best" if beta == result["best_beta"] else ""])
        print_table(f"Penalty calibration ({length_term}); cells: task score (mean interval)",
                    ["beta", "mean score", *names, ""], rows)
        console.print(f"best beta: {result['best_beta']}", highlight=False)
        if plot is not None:
            console.print(f"plot written to {plot}", highlight=False)
