"""`foci run` and `foci ablate`: the whole method, and variants of it side by side."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import typer

from foci_core.cli import console, err_console, print_json, print_table
from foci_core.files import check_output_folder
from foci_core.recipes.recipe import load_recipe
from foci_core.running.pipeline import STAGES, run_recipe
from foci_core.running.runfolder import default_run_dir

from .pipeline_stages import EXECUTOR_HELP, RESUMABLE, executor_overrides
from .recipe import SET_HELP

STAGE_HELP = f"Run only these stages (repeatable): {', '.join(STAGES)}."


def _variant_table(title: str, variants: list[tuple[str, dict]], tasks: list[str]) -> None:
    rows = []
    for label, summary in variants:
        cells = []
        for t in tasks:
            s = summary["tasks"].get(t)
            cells.append(
                "-" if not s or not s["episodes"] else f"{100 * s['success_mean']:.1f} ± {100 * s['success_std']:.1f}"
            )
        rows.append([label, *cells])
    print_table(title, ["variant", *tasks], rows)


def attach(app: typer.Typer) -> None:
    @app.command("run", interrupted=RESUMABLE)
    def run(
        recipe_file: Path = typer.Argument(Path("recipes/quickstart.yaml"), help="Recipe YAML file."),
        out: Path | None = typer.Option(None, "--out", "-o", help="Run folder (default runs/<recipe name>)."),
        set_: list[str] = typer.Option([], "--set", help=SET_HELP),
        fresh: bool = typer.Option(False, "--fresh", help="Redo every stage even if its outputs exist."),
        stage: list[str] = typer.Option([], "--stage", help=STAGE_HELP),
        executor: str | None = typer.Option(None, "--executor", help=EXECUTOR_HELP),
        as_json: bool = typer.Option(False, "--json", help="Print the results as JSON."),
    ) -> None:
        """Collect demos, segment, train, evaluate and report, into one run folder."""
        recipe = load_recipe(recipe_file, [*set_, *executor_overrides(executor)])
        out = check_output_folder(out or default_run_dir(recipe), "--out")
        # with --json, stdout carries only the JSON; progress goes to stderr
        results = run_recipe(
            recipe, out, fresh=fresh, stages=stage or STAGES, console=err_console if as_json else console
        )
        report = results.get("report")
        if as_json:
            print_json({"run_dir": str(out), "results": report})
        elif report:
            _variant_table(f"{recipe.name}: success %", [(recipe.name, report)], recipe.model.tasks)
            console.print(f"report: {out / 'report.md'}")

    @app.command("ablate", interrupted=RESUMABLE)
    def ablate(
        recipe_file: Path = typer.Argument(..., help="Base recipe YAML file."),
        simulator: list[str] = typer.Option([], "--simulator"),
        segmenter: list[str] = typer.Option([], "--segmenter", help="e.g. --segmenter pelt --segmenter fixed20"),
        pose_estimator: list[str] = typer.Option([], "--pose-estimator", help="e.g. noisy-hard"),
        pointcloud_encoder: list[str] = typer.Option([], "--pointcloud-encoder", "--encoder"),
        text_encoder: list[str] = typer.Option([], "--text-encoder"),
        goal_head: list[str] = typer.Option([], "--goal-head", "--head", help="e.g. one-stage"),
        planner: list[str] = typer.Option([], "--planner"),
        embodiment: list[str] = typer.Option([], "--embodiment", "--gripper"),
        policy: list[str] = typer.Option(
            [], "--policy", help="e.g. --policy replay; the recipe's policy settings that it accepts are kept"
        ),
        variant: list[str] = typer.Option(
            [], "--variant", help="'LABEL: key=value; key=value': any settings changed, e.g. '5 demos: demos.count=5'"
        ),
        eval_variant: list[str] = typer.Option(
            [],
            "--eval-variant",
            help="'LABEL: key=value; ...' changed at evaluation only: evaluates the base's checkpoints",
        ),
        base: bool = typer.Option(
            False, "--base", help="Also run the recipe as it is (implied by --variant and --eval-variant)."
        ),
        out: Path | None = typer.Option(
            None, "--out", "-o", help="Folder of the variants (default runs/<name>-ablate)."
        ),
        set_: list[str] = typer.Option([], "--set", help=SET_HELP),
        fresh: bool = typer.Option(False, "--fresh", help="Redo every stage of every variant."),
        executor: str | None = typer.Option(None, "--executor", help=EXECUTOR_HELP),
        as_json: bool = typer.Option(False, "--json", help="Print the table as JSON."),
    ) -> None:
        """Run the recipe once per variant (a part swapped, or settings changed), sharing the demos; one table."""
        from foci_core.running.ablation import build_variants, run_variants

        swaps = {
            "simulator": simulator,
            "segmenter": segmenter,
            "pose_estimator": pose_estimator,
            "pointcloud_encoder": pointcloud_encoder,
            "text_encoder": text_encoder,
            "goal_head": goal_head,
            "planner": planner,
            "embodiment": embodiment,
            "policy": policy,
        }
        # every variant is validated before any runs, so a typo fails in a second, not an hour
        variants = build_variants(
            recipe_file, [*set_, *executor_overrides(executor)], swaps, variant, eval_variant, include_base=base
        )
        root = check_output_folder(out or Path("runs") / f"{variants[0].recipe.name}-ablate", "--out")
        shown = err_console if as_json else console
        for v in variants:
            for kind, keys in v.recipe.dropped.items():
                shown.print(
                    f"{v.label}: {kind} settings of the recipe that {v.recipe.parts[kind].name} does not "
                    f"accept, dropped: {', '.join(keys)}",
                    highlight=False,
                    markup=False,
                )
        command = "foci ablate " + " ".join(shlex.quote(a) for a in sys.argv[2:]) if sys.argv[1:2] == ["ablate"] else ""
        done = run_variants(variants, root, shown, fresh=fresh, command=command)
        summaries = [(v.label, s) for v, s in done]
        if as_json:
            print_json(
                {"recipe": str(recipe_file), "variants": [{"variant": label, "results": s} for label, s in summaries]}
            )
        else:
            _variant_table(
                f"ablation of {variants[0].recipe.name}: success %", summaries, variants[0].recipe.model.tasks
            )
            console.print(f"tables: {root / 'ablation.md'}", highlight=False, markup=False)
