"""Variants of a recipe side by side: `foci ablate`.

A variant is the base recipe with one part swapped (`--segmenter fixed20`), or with any settings
changed (`--variant "5 demos: demos.count=5"`), or changed at evaluation only
(`--eval-variant "w/ GT pose: pose_estimator.type=gt"`): an evaluation-only variant evaluates
the base variant's checkpoints and trains nothing. Variants that keep the simulator share one
demos folder. Each variant has its run folder under the ablation's root; the root gets
`ablation.json`, `ablation.md` (success, training time, failure categories) and `ablation.png`.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from foci_core.errors import FociError
from foci_core.files import read_json_object
from foci_core.plugins.registry import PART_KINDS
from foci_core.recipes.recipe import Recipe, load_recipe
from foci_core.results.ablation_tables import (
    BASE,
    ablation_markdown,
    ablation_plot,
)
from foci_core.results.suite import grounding_of
from foci_core.running.checkpoints import checkpoints_in
from foci_core.running.evaluation import FolderEvaluation, evaluate_folders
from foci_core.running.pipeline import FAILED_FILE, Pipeline
from foci_core.running.runfolder import lock_run_folder, prepare_run_dir, released_after, write_json


@dataclass
class Variant:
    label: str
    recipe: Recipe
    eval_only: bool = False
    changes: list[str] = field(default_factory=list)  # what differs from the base, for the table

    @property
    def folder(self) -> str:
        return re.sub(r"[^A-Za-z0-9_.=+-]+", "-", self.label.replace("=", "-")).strip("-") or "variant"


def parse_variant(text: str, option: str) -> tuple[str, list[str]]:
    """'LABEL: key=value; key=value' -> (LABEL, ['key=value', ...])."""
    label, sep, rest = text.partition(":")
    settings = [s.strip() for s in rest.split(";") if s.strip()]
    if not sep or not label.strip() or not settings or any("=" not in s for s in settings):
        raise FociError(f"{option} {text!r}: expected 'LABEL: key=value; key=value', e.g. '5 demos: demos.count=5'")
    return label.strip(), settings


def build_variants(
    recipe_file: Path,
    overrides: list[str],
    swaps: Mapping[str, Iterable[str]],
    variants: Iterable[str] = (),
    eval_variants: Iterable[str] = (),
    include_base: bool = False,
) -> list[Variant]:
    """Every variant, validated before any runs (a typo fails in a second, not an hour)."""
    base = load_recipe(recipe_file, overrides)
    out: list[Variant] = []
    eval_variants = list(eval_variants)
    variants = list(variants)
    if include_base or eval_variants or variants:
        out.append(Variant(BASE, base))
    for kind, names in swaps.items():
        for name in names:
            recipe = load_recipe(recipe_file, overrides, replace_parts={kind: name})
            dropped = recipe.dropped.get(kind, [])
            changes = [f"{kind}={name}"] + (
                [f"{kind} settings it does not accept dropped: {', '.join(dropped)}"] if dropped else []
            )
            out.append(Variant(f"{kind}={name}", recipe, changes=changes))
    for text, eval_only in [(t, False) for t in variants] + [(t, True) for t in eval_variants]:
        label, settings = parse_variant(text, "--eval-variant" if eval_only else "--variant")
        # `policy.type=replay` swaps the part as --policy does; the other settings then apply to it
        swap, rest = {}, []
        for setting in settings:
            key, _, value = (x.strip() for x in setting.partition("="))
            swapped = key[: -len(".type")] if key.endswith(".type") else None
            if swapped in PART_KINDS:
                swap[swapped] = value
            else:
                rest.append(setting)
        recipe = load_recipe(recipe_file, overrides, replace_parts=swap, overrides_after=rest)
        changes = list(settings) + [
            f"{k} settings it does not accept dropped: {', '.join(v)}" for k, v in recipe.dropped.items()
        ]
        if eval_only:
            changes.append("evaluation only: the base's checkpoints")
        out.append(Variant(label, recipe, eval_only=eval_only, changes=changes))
    if not out:
        out.append(Variant(BASE, base))
    labels = [v.label for v in out]
    dupes = sorted({x for x in labels if labels.count(x) > 1})
    if dupes:
        raise FociError(f"two variants are labelled '{dupes[0]}'; give each its own label")
    check_folders(out)
    return out


# What an ablation's root holds besides its variants' folders.
ROOT_ENTRIES = ("ablation.json", "ablation.md", "ablation.png")


def check_folders(variants: list[Variant]) -> None:
    """Refuse, before any work, variants whose run folders would be one folder (labels that
    differ only in characters a folder name leaves out), or a folder the ablation itself uses."""
    owner: dict[str, str] = {}
    for variant in variants:
        folder = variant.folder
        if folder in ROOT_ENTRIES or folder.startswith("demos-"):
            raise FociError(
                f"variant '{variant.label}' would be run in the folder {folder}/, which the "
                "ablation itself uses; give it another label"
            )
        if folder.lower() in owner:
            raise FociError(
                f"variants '{owner[folder.lower()]}' and '{variant.label}' would both be run in the "
                f"folder {folder}/ (a folder name keeps only letters, digits and _.=+-); give them "
                "labels that differ there"
            )
        owner[folder.lower()] = variant.label


def run_variants(
    variants: list[Variant], root: Path, console: Any, fresh: bool = False, command: str = ""
) -> list[tuple[Variant, dict[str, Any]]]:
    """Run each variant into root/<folder>: every trained variant's demos, segments and training
    first (variants that would collect the same demos share them), then every evaluation
    together on the recipe's executor (so a parallel executor keeps its workers busy across
    variants; an evaluation-only variant evaluates the base's checkpoints), then the reports and
    the ablation's tables. Each stage resumes, so an interrupted ablation keeps what it did."""

    check_folders(variants)
    base_dir = root / variants[0].folder
    with released_after(root, *(root / v.folder for v in variants)):
        for folder in [root] + [root / v.folder for v in variants]:  # every one, before any work
            lock_run_folder(folder)
        return _run_variants(variants, root, console, fresh, command, base_dir)


def _run_variants(
    variants: list[Variant], root: Path, console: Any, fresh: bool, command: str, base_dir: Path
) -> list[tuple[Variant, dict[str, Any]]]:
    pipelines: list[Any] = []
    folders: list[Any] = []
    for variant in variants:
        console.rule(variant.label)
        pipeline = Pipeline(
            variant.recipe,
            root / variant.folder,
            fresh=fresh,
            console=console,
            demos_dir=root / demos_folder(variant.recipe),
        )
        if variant.eval_only:  # the base's checkpoints; its failed tasks fail here too
            prepare_run_dir(variant.recipe, pipeline.run_dir, fresh=fresh)
            failed = pipelines[0].failed_tasks()
            write_json(pipeline.run_dir / FAILED_FILE, failed)
            checkpoints = checkpoints_in(base_dir, variant.recipe, skip=set(failed))
        else:
            pipeline.run(("demos", "segments", "train"))
            checkpoints = {t.name: pipeline.trained_checkpoint(t) for t in pipeline.tasks()}
        pipelines.append(pipeline)
        folders.append(FolderEvaluation(pipeline, checkpoints))
    console.rule("evaluation")
    try:
        evaluate_folders(folders, console)
    finally:
        for pipeline in pipelines:
            pipeline.parts.close()
    done = [(v, p.stage_report()) for v, p in zip(variants, pipelines)]
    write_ablation(root, done, command)
    return done


def demos_folder(recipe: Recipe) -> str:
    """The shared demos folder of variants that would collect the same demos: the same simulator
    with the same settings (perturbations included) and the same demo settings."""
    import hashlib
    import json

    sim = recipe.demo_simulator_choice
    # `demos.simulator` is in the simulator's settings already; left out so that folders named
    # before the key existed keep their names
    key = json.dumps(
        {"simulator": sim.to_dict(), "demos": recipe.model.demos.model_dump(mode="json", exclude={"simulator"})},
        sort_keys=True,
    )
    return f"demos-{sim.name}-{hashlib.sha1(key.encode()).hexdigest()[:8]}"


def training_seconds(run_dir: Path, task: str) -> float | None:
    """Seconds the train stage took for `task` in a run folder (None: not trained there)."""

    for folder in (run_dir / "checkpoints" / task, run_dir / "checkpoints" / "all-tasks"):
        data = read_json_object(folder / "training.json")
        tasks = data.get("tasks") if data is not None else None
        if data is not None and task in (tasks if isinstance(tasks, list) else [task]):
            seconds = data.get("seconds")  # a damaged record tells no time, and stops nothing
            return float(seconds) if isinstance(seconds, (int, float)) and not isinstance(seconds, bool) else None
    return None


def write_ablation(root: Path, done: list[tuple[Variant, dict[str, Any]]], command: str = "") -> None:
    tasks: list[str] = []
    for _, summary in done:
        tasks += [t for t in summary["tasks"] if t not in tasks]
    rows = []
    for variant, summary in done:
        per_task = {}
        for task in tasks:
            s = summary["tasks"].get(task, {})
            seconds = None if variant.eval_only else training_seconds(root / variant.folder, task)
            per_task[task] = {**s, "training_seconds": seconds}
        rows.append(
            {
                "variant": variant.label,
                "folder": variant.folder,
                "eval_only": variant.eval_only,
                "changes": variant.changes,
                "results": {**summary, "tasks": per_task},
            }
        )
    grounding = grounding_of(tasks)
    write_json(root / "ablation.json", {"command": command, "tasks": tasks, "grounding": grounding, "variants": rows})
    (root / "ablation.md").write_text(ablation_markdown(rows, tasks, command, grounding))
    if rows and tasks:
        ablation_plot(root / "ablation.png", rows, tasks)
