"""`foci run` and `foci ablate`: the whole method, and variants of it side by side."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from foci_core.files import check_output_folder
from foci_core.pipeline import STAGES, Pipeline, evaluate_pipelines, run_recipe
from foci_core.recipe import load_recipe
from foci_core.runfolder import default_run_dir, write_json

from ..console import console, err_console, print_json, print_table
from .pipeline_stages import EXECUTOR_HELP, RESUMABLE, executor_overrides
from .recipe import SET_HELP

STAGE_HELP = f"Run only these stages (repeatable): {', '.join(STAGES)}."
def _variant_table(title: str, variants: list[tuple[str, dict]], tasks: list[str]) -> None:
    rows = []
    for label, summary in variants:
        cells = []
        for t in tasks:
            s = summary["tasks"].get(t)
            cells.append("-" if not s or not s["episodes"] else
                         f"{100 * s['success_mean']:.1f} ± {100 * s['success_std']:.1f}")
        rows.append([label, *cells])
    print_table(title, ["variant", *tasks], rows)


def attach(app: typer.Typer) -> None:
    @app.command("run", interrupted=RESUMABLE)
    def run(
        recipe_file: Path = typer.Argument(Path("recipes/quickstart.yaml"), help="Recipe YAML file."),
        out: Optional[Path] = typer.Option(None, "--out", "-o", help="Run folder (default runs/<recipe name>)."),
        set_: List[str] = typer.Option([], "--set", help=SET_HELP),
        fresh: bool = typer.Option(False, "--fresh", help="Redo every stage even if its outputs exist."),
        stage: List[str] = typer.Option([], "--stage", help=STAGE_HELP),
        executor: Optional[str] = typer.Option(None, "--executor", help=EXECUTOR_HELP),
        as_json: bool = typer.Option(False, "--json", help="Print the results as JSON."),
    ) -> None:
        """Collect demos, segment, train, evaluate and report, into one run folder."""
        recipe = load_recipe(recipe_file, [*set_, *executor_overrides(executor)])
        out = check_output_folder(out or default_run_dir(recipe), "--out")
        # with --json, stdout carries only the JSON; progress goes to stderr
        results = run_recipe(recipe, out, fresh=fresh, stages=stage or STAGES,
                             console=err_console if as_json else console)
        report = results.get("report")
        if as_json:
            print_json({"run_dir": str(out), "results": report})
        elif report:
            _variant_table(f"{recipe.name}: success %", [(recipe.name, report)], recipe.model.tasks)
            console.print(f"report: {out / 'report.md'}")

    @app.command("ablate", interrupted=RESUMABLE)
    def ablate(
        recipe_file: Path = typer.Argument(..., help="Base recipe YAML file."),
        simulator: List[str] = typer.Option([], "--simulator"),
        segmenter: List[str] = typer.Option([], "--segmenter", help="e.g. --segmenter pelt --segmenter fixed20"),
        pose_estimator: List[str] = typer.Option([], "--pose-estimator", help="e.g. noisy-hard"),
        pointcloud_encoder: List[str] = typer.Option([], "--pointcloud-encoder", "--encoder"),
        text_encoder: List[str] = typer.Option([], "--text-encoder"),
        goal_head: List[str] = typer.Option([], "--goal-head", "--head", help="e.g. one-stage"),
        planner: List[str] = typer.Option([], "--planner"),
        embodiment: List[str] = typer.Option([], "--embodiment", "--gripper"),
        policy: List[str] = typer.Option([], "--policy"),
        out: Optional[Path] = typer.Option(None, "--out", "-o", help="Folder of the variants (default runs/<name>-ablate)."),
        set_: List[str] = typer.Option([], "--set", help=SET_HELP),
        fresh: bool = typer.Option(False, "--fresh", help="Redo every stage of every variant."),
        executor: Optional[str] = typer.Option(None, "--executor", help=EXECUTOR_HELP),
        as_json: bool = typer.Option(False, "--json", help="Print the table as JSON."),
    ) -> None:
        """Run the recipe once per variant (one part swapped each), sharing the demos; one table."""
        choices = {"simulator": simulator, "segmenter": segmenter, "pose_estimator": pose_estimator,
                   "pointcloud_encoder": pointcloud_encoder, "text_encoder": text_encoder,
                   "goal_head": goal_head, "planner": planner, "embodiment": embodiment, "policy": policy}
        set_ = [*set_, *executor_overrides(executor)]
        base = load_recipe(recipe_file, set_)
        variants: list[tuple[str, dict[str, str]]] = []
        for kind, names in choices.items():
            for name in names:
                variants.append((f"{kind}={name}", {kind: name}))
        if not variants:
            variants = [("base", {})]
        # Validate every variant before running any, so a typo fails in a second, not an hour.
        recipes = [(label, load_recipe(recipe_file, set_, replace_parts=swap)) for label, swap in variants]
        root = check_output_folder(out or Path("runs") / f"{base.name}-ablate", "--out")
        # Demos depend only on the simulator and the demo settings: variants that keep the
        # simulator share one demos folder.
        shown = err_console if as_json else console
        # Every variant is trained first, then all are evaluated together, so a parallel
        # executor keeps its workers busy across variants.
        pipelines = []
        for label, recipe in recipes:
            sim = recipe.parts["simulator"].name
            shown.rule(label)
            pipeline = Pipeline(recipe, root / label.replace("=", "-"), fresh=fresh, console=shown,
                                demos_dir=root / f"demos-{sim}")
            pipeline.run(("demos", "segments", "train"))
            pipelines.append(pipeline)
        shown.rule("evaluation")
        reports = evaluate_pipelines(pipelines, shown)
        summaries = [(label, report) for (label, _), report in zip(recipes, reports)]
        write_json(root / "ablation.json", {"recipe": str(recipe_file), "variants":
                                            [{"variant": l, "results": s} for l, s in summaries]})
        if as_json:
            print_json({"recipe": str(recipe_file), "variants": [{"variant": l, "results": s} for l, s in summaries]})
        else:
            _variant_table(f"ablation of {base.name}: success %", summaries, base.model.tasks)
