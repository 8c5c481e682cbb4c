"""`foci demos collect|info|show`: record expert demos into HDF5 files and inspect them."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from ..base import FociTyper
from ..console import console, print_json, print_table


def attach(app: typer.Typer) -> None:
    demos = FociTyper(help="Record scripted-expert demos and inspect demo files.")
    app.add_typer(demos, name="demos")

    @demos.command("collect")
    def collect(
        task: str = typer.Option(..., "--task", "-t", help="Task name (see `foci tasks`)."),
        n: int = typer.Option(10, "-n", "--num", min=1, help="Demos to keep."),
        seed: int = typer.Option(0, "--seed", help="First episode seed; later demos use the next seeds."),
        out: Path = typer.Option(..., "--out", "-o", help="HDF5 file to write (a .json sidecar goes beside it)."),
        keep_failures: bool = typer.Option(False, "--keep-failures", help="Also keep demos whose expert failed."),
        max_attempts: Optional[int] = typer.Option(None, "--max-attempts", help="Seeds to try at most (default 3n)."),
        simulator: Optional[str] = typer.Option(None, "--simulator", help="Simulator part (default: the task's own)."),
        as_json: bool = typer.Option(False, "--json", help="Print a JSON summary."),
    ) -> None:
        """Run the task's scripted expert from consecutive seeds and write the demos to OUT."""
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        from foci_core.collect import collect_demos, save_collection
        from foci_core.errors import FociError
        from foci_core.registry import get_registry

        if out.suffix not in (".h5", ".hdf5"):
            raise FociError(f"--out {out}: demo files end in .h5 or .hdf5")
        registry = get_registry()
        entry = registry.task(task)
        sim = registry.build("simulator", simulator or entry.simulator)
        attempts = max_attempts or 3 * n
        try:
            with Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                          TextColumn("{task.fields[note]}"), TimeElapsedColumn(), console=console,
                          disable=as_json, transient=False) as progress:
                bar = progress.add_task(f"collect {task}", total=n, note="")

                def shown(collection, seed):
                    progress.update(bar, completed=len(collection.demos),
                                    note=f"seed {seed}, {len(collection.failed_seeds)} failed")

                collection = collect_demos(sim, entry.spec, n, seed, attempts, keep_failures, shown)
            written = save_collection(out, entry.spec, collection.demos)
        finally:
            sim.close()
        tried, failed = collection.tried, collection.failed_seeds
        summary = {"file": str(out), "task": task, "kept": written, "tried": tried, "failed_seeds": failed}
        if as_json:
            print_json(summary)
        else:
            console.print(f"wrote {written} demos of {task} to {out} ({tried} seeds tried, "
                          f"{len(failed)} expert failures)")
        if written < n:
            raise FociError(f"only {written} of {n} demos succeeded in {tried} seeds; "
                            "raise --max-attempts or pass --keep-failures")

    @demos.command("info")
    def info(
        file: Path = typer.Argument(..., help="Demo file (.h5)."),
        as_json: bool = typer.Option(False, "--json", help="Print JSON."),
    ) -> None:
        """Summarise a demo file: versions, environment, and each demo's seed, length and subtasks."""
        from foci_core.demofile import DemoFile

        with DemoFile(file) as f:
            summary = f.info()
        if as_json:
            print_json(summary)
            return
        head = {k: v for k, v in summary.items() if k not in ("episodes",)}
        console.print("  ".join(f"[bold]{k}[/bold]={v}" for k, v in head.items()))
        print_table(f"demos in {file}", ["demo", "seed", "success", "steps", "subtask ends", "observed at"],
                    [[r["demo"], r["seed"], r["success"], r["steps"], r["subtask_ends"], r["observations"]]
                     for r in summary["episodes"]])

    @demos.command("show")
    def show(
        file: Path = typer.Argument(..., help="Demo file (.h5)."),
        demo: int = typer.Option(0, "--demo", "-k", help="Which demo (0-based)."),
        out: Path = typer.Option(..., "--out", "-o", help="PNG to write."),
    ) -> None:
        """Plot one demo: the TCP path over the object clouds of its first frame, in 3-D."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from foci_core.demofile import DemoFile

        with DemoFile(file) as f:
            d = f.load(demo)
        fig = plt.figure(figsize=(8, 6))
        ax = fig.add_subplot(projection="3d")
        first = d.observations[min(d.observations)]
        for name, pts in first.clouds.items():
            if len(pts):
                ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], s=2, label=f"{name} ({len(pts)} pts)")
        path = d.tcp_poses.translation
        ax.plot(path[:, 0], path[:, 1], path[:, 2], "k-", lw=1, label="TCP")
        closed = d.gripper_closed
        ax.scatter(path[closed, 0], path[closed, 1], path[closed, 2], c="r", s=4, label="gripper closed")
        for i, t in enumerate(d.subtask_ends):
            ax.scatter(*path[t], marker="*", s=80, c="m")
            ax.text(*path[t], f" end {i}")
        ax.set_xlabel("x [m]"), ax.set_ylabel("y [m]"), ax.set_zlabel("z [m]")
        ax.set_title(f"{d.task} seed {d.seed} ({'success' if d.success else 'failure'})")
        ax.legend(loc="upper left", fontsize=7)
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=120)
        plt.close(fig)
        console.print(f"wrote {out}")
