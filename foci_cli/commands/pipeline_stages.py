"""`foci train`, `foci eval` and `foci report`: the pipeline's stages one at a time."""

from __future__ import annotations

from pathlib import Path

import typer

from foci_core.cli import console, err_console, print_json, print_table
from foci_core.errors import DataFileError, FociError
from foci_core.files import check_output_folder
from foci_core.recipes.recipe import load_recipe
from foci_core.running.checkpoints import checkpoints_in
from foci_core.running.executors import EXECUTORS
from foci_core.running.pipeline import Pipeline, evaluate_run
from foci_core.running.runfolder import default_run_dir, lock_run_folder

from .recipe import SET_HELP

RESUMABLE = "interrupted; the demos, checkpoints and episodes finished so far are kept: run the same command to resume"
EXECUTOR_HELP = (
    "Where evaluation episodes run: auto (local where there are enough episodes to pay "
    "each worker's warm-up, else serial), serial, local (a process pool over the cores) or ray "
    "(RAY_ADDRESS's cluster, else a local Ray instance); default: the recipe's executor. "
    "Results are the same on each."
)


def executor_overrides(executor: str | None) -> list[str]:
    """`--executor NAME` as the recipe override it stands for."""
    if executor is None:
        return []
    if executor not in EXECUTORS:
        raise FociError(f"--executor {executor!r}: unknown executor; accepted: {', '.join(EXECUTORS)}")
    return [f"executor.type={executor}"]


def _summary_table(title: str, summary: dict) -> None:
    rows = []
    for task, s in summary["tasks"].items():
        failures = ", ".join(f"{k}: {v}" for k, v in sorted(s["failures"].items())) or "-"
        mean = "-" if not s["episodes"] else f"{100 * s['success_mean']:.1f} ± {100 * s['success_std']:.1f}"
        rows.append([task, mean, s["episodes"], s["runs"], failures])
    print_table(title, ["task", "success %", "episodes", "runs", "failures"], rows)


def attach(app: typer.Typer) -> None:
    @app.command("train", interrupted=RESUMABLE)
    def train(
        recipe_file: Path = typer.Argument(..., help="Recipe YAML file."),
        out: Path | None = typer.Option(None, "--out", "-o", help="Run folder (default runs/<recipe name>)."),
        set_: list[str] = typer.Option([], "--set", help=SET_HELP),
        fresh: bool = typer.Option(False, "--fresh", help="Collect, segment and train again."),
    ) -> None:
        """Collect demos (if missing), segment them and train the policy; resumable."""
        recipe = load_recipe(recipe_file, set_)
        out = check_output_folder(out or default_run_dir(recipe), "--out")
        results = Pipeline(recipe, out, fresh=fresh, console=console).run(["demos", "segments", "train"])
        for task, path in results["train"].items():
            console.print(f"{task}: checkpoint {path}")

    @app.command("eval", interrupted=RESUMABLE)
    def evaluate(
        recipe_file: Path = typer.Argument(..., help="Recipe YAML file."),
        checkpoint: Path = typer.Option(..., "--checkpoint", "-c", help="Run folder or checkpoint folder."),
        episodes: int | None = typer.Option(
            None, "--episodes", min=1, max=100_000, help="Episodes per run (default: the recipe's)."
        ),
        runs: int | None = typer.Option(None, "--runs", min=1, max=1000, help="Runs (default: the recipe's)."),
        out: Path | None = typer.Option(None, "--out", "-o", help="Where results go (default: <checkpoint>/eval)."),
        set_: list[str] = typer.Option([], "--set", help=SET_HELP),
        fresh: bool = typer.Option(False, "--fresh", help="Discard earlier results instead of resuming."),
        executor: str | None = typer.Option(None, "--executor", help=EXECUTOR_HELP),
        as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
    ) -> None:
        """Evaluate a trained policy on unseen episodes; one JSONL line per episode, resumable."""
        overrides = [*set_, *executor_overrides(executor)]
        if episodes is not None:
            overrides.append(f"evaluation.episodes={episodes}")
        if runs is not None:
            overrides.append(f"evaluation.runs={runs}")
        recipe = load_recipe(recipe_file, overrides)
        if not checkpoint.is_dir():
            raise DataFileError(
                f"--checkpoint {checkpoint}: "
                + ("a file; give the run folder or checkpoint folder" if checkpoint.exists() else "no such folder")
            )
        out = check_output_folder(out or checkpoint / "eval", "--out")
        ckpts = checkpoints_in(checkpoint, recipe)
        summary = evaluate_run(recipe, out, ckpts, fresh=fresh, console=err_console if as_json else console)
        if as_json:
            print_json(summary)
        else:
            _summary_table(f"{recipe.name}: evaluation", summary)
            console.print(f"results: {out / 'results.jsonl'}")

    @app.command("report")
    def report(
        run_dir: Path = typer.Argument(
            ..., help="A run folder (with recipe.yaml and results.jsonl), or an ablation folder (with ablation.json)."
        ),
        as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
        into: Path | None = typer.Option(
            None,
            "--into",
            help="An ablation's tables go into this Markdown "
            "page (e.g. docs/results/<topic>.md, or the index docs/RESULTS.md for the main table), as the "
            "section --section.",
        ),
        section: str | None = typer.Option(None, "--section", help="Title of that section."),
        curve: str | None = typer.Option(
            None,
            "--curve",
            help="An ablation's suite average against this "
            "numeric recipe setting, one line per other change (e.g. "
            "demos.count: the data-efficiency curve); a PNG in the folder.",
        ),
    ) -> None:
        """Rebuild results.json and report.md of a run folder from its results.jsonl; or put an
        ablation's tables into a results page."""
        if into is not None or section is not None:
            import shlex
            import sys

            from foci_core.results.ablation_tables import ablation_section
            from foci_core.results.pages import read_results_page, write_section

            if into is None or not section:
                raise FociError("--into and --section go together: the page and the title of its section")
            read_results_page(into)  # a file that is not a results page is refused before anything is made
            command = "foci " + " ".join(shlex.quote(a) for a in sys.argv[1:])
            write_section(into, section, ablation_section(run_dir, section, into, command, curve=curve))
            console.print(f"{into}: section '{section}' written", markup=False, highlight=False)
            return
        if curve is not None:
            from foci_core.results.ablation_tables import read_ablation
            from foci_core.results.curves import curve_file_name, curve_markdown, curve_plot, curve_points

            lines = curve_points(run_dir, read_ablation(run_dir), curve)
            plot = curve_plot(run_dir / curve_file_name(curve), lines, curve, run_dir.name)
            console.print(curve_markdown(lines, curve), markup=False, highlight=False)
            console.print(f"plot: {plot}", markup=False, highlight=False)
            return
        recipe_path = run_dir / "recipe.yaml"
        if not run_dir.is_dir():
            raise DataFileError(f"{run_dir}: " + ("a file, not a run folder" if run_dir.exists() else "no such folder"))
        if not recipe_path.is_file():
            raise DataFileError(f"{run_dir}: not a run folder (no recipe.yaml)")
        try:
            recipe = load_recipe(recipe_path)
        except FociError as exc:
            from foci_core.running.runfolder import missing_parts

            missing = missing_parts(run_dir)
            if not missing:
                raise
            raise type(exc)(
                f"{exc}; this run used {', '.join(missing)}, which is not installed now: "
                "install it again to use the folder"
            ) from None
        pipeline = Pipeline(recipe, run_dir, console=console)
        if not pipeline.results_path().is_file():
            raise FociError(f"{run_dir}: no results.jsonl yet: run `foci eval` or `foci run` first")
        check_output_folder(run_dir, None)  # results.json, report.md and success.png go here
        lock_run_folder(run_dir)  # not while another command writes the folder
        summary = pipeline.stage_report()
        if as_json:
            print_json(summary)
        else:
            _summary_table(f"{recipe.name}: results", summary)
            console.print(f"report: {run_dir / 'report.md'}")
