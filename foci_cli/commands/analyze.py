"""`foci analyze variance|intervals FILE`: how much segmenting removes cross-demo variability."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from ..base import FociTyper
from ..console import print_json, print_table


def _fmt(x) -> str:
    return "—" if x is None else f"{x:.2f}"


def attach(app: typer.Typer) -> None:
    group = FociTyper(help="Analyse the interaction segments of a demo file.")
    app.add_typer(group, name="analyze")

    @group.command("variance")
    def variance(
        file: Path = typer.Argument(..., help="Demo file with several demos of a task."),
        segmenter: str = typer.Option("pelt", "--segmenter", "-s", help="Segmenter name or alias."),
        settings: Optional[List[str]] = typer.Option(None, "--set", help="Segmenter parameter key=value."),
        waypoints: int = typer.Option(50, "--waypoints", min=2, help="Resampled waypoints per trajectory."),
        as_json: bool = typer.Option(False, "--json", help="Print JSON."),
    ) -> None:
        """Cross-demo translation (cm) / rotation (deg) std: full TCP trajectories vs GOI/OOI segments."""
        from foci_segmentation.analysis import variability
        from foci_segmentation.cli_support import build_segmenter, group_by_task, read_demo_file

        part = build_segmenter(segmenter, settings or [])
        reports = [variability(demos, task, part, waypoints)
                   for task, demos in group_by_task(read_demo_file(file), 2, "a spread across demos", file)]
        if as_json:
            print_json({"file": str(file), "reports": reports})
            return
        rows = []
        for r in reports:
            full = r["full"]
            rows.append([f"{r['task']} ({r['demos']} demos)", "full: TCP in world", _fmt(full["translation_cm"]),
                         _fmt(full["rotation_deg"]), "", "", ""])
            for s in r["subtasks"]:
                rows.append(["", f"{s['kind']} {s['subtask']}: {s['source']} in {s['target']}",
                             _fmt(s["translation_cm"]), _fmt(s["rotation_deg"]),
                             _fmt(s["translation_reduction_pct"]), _fmt(s["rotation_reduction_pct"]),
                             _fmt(s["interval_mean"])])
        print_table(f"Cross-demo std of {file} ({segmenter}, {waypoints} waypoints); "
                    "t = translation (cm), r = rotation (deg), len = mean interval (frames)",
                    ["task", "trajectory", "t std", "r std", "t ↓%", "r ↓%", "len"], rows)

    @group.command("intervals")
    def intervals_cmd(
        file: Path = typer.Argument(..., help="Demo file."),
        segmenter: str = typer.Option("pelt", "--segmenter", "-s", help="Segmenter name or alias."),
        settings: Optional[List[str]] = typer.Option(None, "--set", help="Segmenter parameter key=value."),
        as_json: bool = typer.Option(False, "--json", help="Print JSON."),
    ) -> None:
        """Interval length (frames) mean and std per subtask kind."""
        from foci_segmentation.analysis import intervals
        from foci_segmentation.cli_support import build_segmenter, group_by_task, read_demo_file

        part = build_segmenter(segmenter, settings or [])
        reports = [intervals(demos, task, part) for task, demos in group_by_task(read_demo_file(file))]
        if as_json:
            print_json({"file": str(file), "reports": reports})
            return
        rows = [[r["task"], k, v["count"], f"{v['mean']:.1f}", f"{v['std']:.1f}", v["min"], v["max"],
                 f"{v['fraction_mean']:.2f}"] for r in reports for k, v in r["kinds"].items()]
        print_table(f"Interaction interval lengths of {file} ({segmenter})",
                    ["task", "kind", "segments", "mean", "std", "min", "max", "of subtask"], rows)
