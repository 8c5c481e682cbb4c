"""`foci demos collect|info|compare|show`: record expert demos into HDF5 files and inspect them."""

from __future__ import annotations

from pathlib import Path

import typer

from foci_core.cli import FociTyper, console, print_json, print_table, say, styled
from foci_core.cli.console import progress_bar
from foci_core.parts.config import LARGEST_INT


def attach(app: typer.Typer) -> None:
    demos = FociTyper(help="Record scripted-expert demos and inspect demo files.")
    app.add_typer(demos, name="demos")
    from .demos_lerobot import attach as attach_lerobot

    attach_lerobot(demos)

    @demos.command(
        "collect",
        interrupted="interrupted; the demos finished so far are kept in {out}.partial/: run the same command to resume",
    )
    def collect(
        task: str = typer.Option(..., "--task", "-t", help="Task name (see `foci tasks`)."),
        n: int = typer.Option(10, "-n", "--num", min=1, max=1000, help="Demos to keep."),
        seed: int = typer.Option(
            0, "--seed", min=0, max=LARGEST_INT, help="First episode seed; later demos use the next seeds."
        ),
        out: Path = typer.Option(..., "--out", "-o", help="HDF5 file to write (a .json sidecar goes beside it)."),
        keep_failures: bool = typer.Option(False, "--keep-failures", help="Also keep demos whose expert failed."),
        max_attempts: int | None = typer.Option(
            None, "--max-attempts", min=1, max=100_000, help="Seeds to try at most (default 3n)."
        ),
        simulator: str | None = typer.Option(None, "--simulator", help="Simulator part (default: the task's own)."),
        fresh: bool = typer.Option(
            False, "--fresh", help="Replace OUT, and discard an interrupted collection into it."
        ),
        as_json: bool = typer.Option(False, "--json", help="Print a JSON summary."),
    ) -> None:
        """Run the task's scripted expert from consecutive seeds and write the demos to OUT.

        Each finished demo is kept at once in OUT.partial/; an interrupted collection resumes
        from the next seed when the same command runs again."""

        from foci_core.errors import FociError
        from foci_core.files import check_output_file, check_output_folder
        from foci_core.plugins.registry import get_registry
        from foci_core.running.collect import collect_to_file, partial_folder

        check_output_file(out, "--out", suffixes=(".h5", ".hdf5"))
        check_output_folder(partial_folder(out), None)
        if out.exists() and not fresh:
            raise FociError(f"--out {out} exists; pass --fresh to replace it, or choose another file")
        registry = get_registry()
        entry = registry.task(task)
        sim_name = simulator or entry.simulator
        sim = registry.build("simulator", sim_name)
        attempts = max_attempts if max_attempts is not None else 3 * n
        settings = {
            "simulator": sim_name,
            "config": sim.config.model_dump(mode="json") if hasattr(getattr(sim, "config", None), "model_dump") else {},
        }
        try:
            with progress_bar(console, field="note", disable=as_json, transient=False) as progress:
                bar = progress.add_task(f"collect {task}", total=n, note="")

                def shown(collection, seed):
                    progress.update(
                        bar, completed=collection.kept, note=f"seed {seed}, {len(collection.failed_seeds)} failed"
                    )

                collection = collect_to_file(
                    sim, entry.spec, out, n, seed, attempts, keep_failures, shown, settings=settings, fresh=fresh
                )
        finally:
            sim.close()
        written, tried, failed = collection.kept, collection.tried, collection.failed_seeds
        summary = {
            "file": str(out),
            "task": task,
            "kept": written,
            "tried": tried,
            "failed_seeds": failed,
            "resumed": collection.resumed,
        }
        if as_json:
            print_json(summary)
        else:
            resumed = f", {collection.resumed} of them before an interruption" if collection.resumed else ""
            say(
                f"wrote {written} demos of {task} to {out} ({tried} seeds tried{resumed}, "
                f"{len(failed)} expert failures)"
            )
        if written < n:
            raise FociError(
                f"only {written} of {n} demos succeeded in {tried} seeds; raise --max-attempts or pass --keep-failures"
            )

    @demos.command("info")
    def info(
        file: Path = typer.Argument(..., help="Demo file (.h5)."),
        as_json: bool = typer.Option(False, "--json", help="Print JSON."),
    ) -> None:
        """Summarise a demo file: versions, environment, and each demo's seed, length and subtasks."""
        from foci_core.data.demofile import DemoFile

        with DemoFile(file) as f:
            summary = f.info()
        if as_json:
            print_json(summary)
            return
        head = {k: v for k, v in summary.items() if k not in ("episodes",)}
        pieces = []
        for k, v in head.items():
            pieces += [styled(k, "bold"), f"={v}  "]
        say(*pieces)
        print_table(
            f"demos in {file}",
            ["demo", "seed", "success", "steps", "subtask ends", "observed at"],
            [
                [r["demo"], r["seed"], r["success"], r["steps"], r["subtask_ends"], r["observations"]]
                for r in summary["episodes"]
            ],
        )

    @demos.command("compare")
    def compare(
        first: Path = typer.Argument(..., help="Demo file (.h5)."),
        second: Path = typer.Argument(..., help="Demo file (.h5) to compare it with."),
        as_json: bool = typer.Option(False, "--json", help="Print JSON."),
    ) -> None:
        """Whether two demo files hold the same demonstrations: every array, attribute and meta
        key, less the recording's wall time (e.g. demos recorded again at another commit)."""
        from foci_core.data.demo_digest import compare_files

        rows = compare_files(first, second)
        if as_json:
            print_json({"same": not rows, "differences": rows})
        elif not rows:
            say(f"{first} and {second} hold the same demonstrations")
        else:
            print_table(
                f"{len(rows)} differences", ["item", "difference"], [[r["item"], r["difference"]] for r in rows]
            )

    @demos.command("show")
    def show(
        file: Path = typer.Argument(..., help="Demo file (.h5)."),
        demo: int = typer.Option(0, "--demo", "-k", min=0, help="Which demo (0-based)."),
        out: Path = typer.Option(..., "--out", "-o", help="PNG to write."),
    ) -> None:
        """Plot one demo: the TCP path over the object clouds of its first frame, in 3-D."""
        from foci_core.files import atomic_output, check_output_file

        check_output_file(out, "--out", suffixes=(".png",))
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from foci_core.data.demofile import DemoFile

        with DemoFile(file) as f:
            d = f.load(demo)
        if not d.observations:
            from foci_core.errors import DataFileError

            raise DataFileError(f"{file}: demo {demo} has no observations to plot")
        fig = demo_figure(d, plt)
        with atomic_output(out) as tmp:
            fig.savefig(tmp, dpi=120)
        plt.close(fig)
        say(f"wrote {out}")


def demo_figure(d, plt):
    """One demo in 3-D: its first frame's object clouds, the TCP path, where the gripper is closed
    and each subtask's end; drawn with equal axes, so distances and angles look as they are."""
    import numpy as np

    fig = plt.figure(figsize=(8, 6))
    ax = fig.add_subplot(projection="3d")
    first = d.observations[min(d.observations)]
    drawn = []
    for name, pts in first.clouds.items():
        if len(pts):
            ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], s=2, label=f"{name} ({len(pts)} pts)")
            drawn.append(pts)
    path = d.tcp_poses.translation
    ax.plot(path[:, 0], path[:, 1], path[:, 2], "k-", lw=1, label="TCP")
    drawn.append(path)
    closed = d.gripper_closed
    ax.scatter(path[closed, 0], path[closed, 1], path[closed, 2], c="r", s=4, label="gripper closed")
    for i, t in enumerate(d.subtask_ends):
        ax.scatter(*path[t], marker="*", s=80, c="m")
        ax.text(*path[t], f" end {i}")
    everything = np.concatenate(drawn)
    low, high = everything.min(axis=0), everything.max(axis=0)
    centre, half = (low + high) / 2, max(float(np.max(high - low)) / 2, 1e-3)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))  # a cube of space looks like a cube
    ax.set_xlabel("x [m]"), ax.set_ylabel("y [m]"), ax.set_zlabel("z [m]")
    ax.set_title(f"{d.task} seed {d.seed} ({'success' if d.success else 'failure'})")
    ax.legend(loc="upper left", fontsize=7)
    return fig
