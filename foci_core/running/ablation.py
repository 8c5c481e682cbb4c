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
from foci_core.plugins.registry import PART_KINDS
from foci_core.recipes.recipe import Recipe, load_recipe
from foci_core.running.runfolder import write_json

BASE = "base"
FAILURES = ("pose_estimate", "planning", "grasp", "execution")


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
    from foci_core.running.runfolder import lock_run_folder, released_after

    check_folders(variants)
    base_dir = root / variants[0].folder
    with released_after(root, *(root / v.folder for v in variants)):
        for folder in [root] + [root / v.folder for v in variants]:  # every one, before any work
            lock_run_folder(folder)
        return _run_variants(variants, root, console, fresh, command, base_dir)


def _run_variants(
    variants: list[Variant], root: Path, console: Any, fresh: bool, command: str, base_dir: Path
) -> list[tuple[Variant, dict[str, Any]]]:
    from foci_core.running.evaluation import FolderEvaluation, evaluate_folders
    from foci_core.running.pipeline import FAILED_FILE, Pipeline, checkpoints_in
    from foci_core.running.runfolder import prepare_run_dir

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
    from foci_core.files import read_json_object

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


def _cell(s: Mapping[str, Any]) -> str:
    if s.get("failed"):
        return "failed"
    if not s.get("episodes"):
        return "-"
    return f"{100 * s['success_mean']:.1f} ± {100 * s['success_std']:.1f}"


def suite_mean(row: Mapping[str, Any]) -> float | None:
    """Mean success over the tasks a variant has results for (equal weight per task)."""
    means = [s["success_mean"] for s in row["results"]["tasks"].values() if s.get("episodes")]
    return sum(means) / len(means) if means else None


def grounding_of(tasks: Iterable[str]) -> dict[str, str]:
    """Task -> its `TaskSpec.grounding_difficulty`, for the registered ones among `tasks`."""
    from foci_core.plugins.registry import get_registry

    registered = get_registry().tasks
    return {t: registered[t].spec.grounding_difficulty for t in tasks if t in registered}


def group_means(row: Mapping[str, Any], grounding: Mapping[str, str]) -> dict[str, float | None]:
    """Mean success over each grounding group's tasks (equal weight per task), the groups in
    GROUNDING_DIFFICULTIES' order, those without tasks left out: the paper reports its
    RLBench-18 so (easy 79.6 %, hard 7.8 %)."""
    from foci_core.types import GROUNDING_DIFFICULTIES

    out: dict[str, float | None] = {}
    for group in GROUNDING_DIFFICULTIES:
        members = [t for t, g in grounding.items() if g == group and t in row["results"]["tasks"]]
        if members:
            means = [
                row["results"]["tasks"][t]["success_mean"]
                for t in members
                if row["results"]["tasks"][t].get("episodes")
            ]
            out[group] = sum(means) / len(means) if means else None
    return out


def ablation_markdown(
    rows: list[dict[str, Any]], tasks: list[str], command: str = "", grounding: Mapping[str, str] | None = None
) -> str:
    """The ablation's tables; with `grounding` (task -> easy | hard), each group's average
    follows the suite's."""
    lines = ["# Ablation", ""]
    if command:
        lines += ["```", command, "```", ""]
    base = next((suite_mean(row) for row in rows if row["folder"] == BASE), None)
    # a drop as robustness studies report it (COLOSSEUM: 58.9 -> 25.3 is a 57 % drop)
    relative = ["vs base"] if base else []
    grounding = {t: g for t, g in (grounding or {}).items() if t in tasks}
    groups = list(group_means({"results": {"tasks": dict.fromkeys(tasks, {})}}, grounding))
    lines += [
        "Success % (mean ± std over runs):",
        "",
        "| variant | " + " | ".join(tasks + ["average"] + [f"{g} average" for g in groups] + relative) + " |",
        "|---" * (len(tasks) + 2 + len(groups) + len(relative)) + "|",
    ]
    for row in rows:
        mean = suite_mean(row)
        by_group = group_means(row, grounding)
        cells = [_cell(row["results"]["tasks"][t]) for t in tasks] + ["-" if mean is None else f"{100 * mean:.1f}"]
        cells += ["-" if (g_mean := by_group.get(g)) is None else f"{100 * g_mean:.1f}" for g in groups]
        if relative:
            cells.append(
                "-" if mean is None or base is None or row["folder"] == BASE else f"{100 * (mean - base) / base:+.1f} %"
            )
        lines.append(f"| {row['variant']} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Failure categories, % of each variant's episodes:",
        "",
        "| variant | episodes | success | " + " | ".join(FAILURES) + " |",
        "|---" * (len(FAILURES) + 3) + "|",
    ]
    for row in rows:
        stats = row["results"]["tasks"].values()
        episodes = sum(s.get("episodes", 0) for s in stats)
        counts = {f: sum(s.get("failures", {}).get(f, 0) for s in stats) for f in FAILURES}
        wins = sum(round(s.get("success_mean", 0) * s.get("episodes", 0)) for s in stats if s.get("episodes"))

        def pct(n: int, episodes: int = episodes) -> str:
            return f"{100 * n / episodes:.1f}" if episodes else "-"

        lines.append(
            f"| {row['variant']} | {episodes} | {pct(wins)} | " + " | ".join(pct(counts[f]) for f in FAILURES) + " |"
        )
    lines += [
        "",
        "Training time (s) per task:",
        "",
        "| variant | " + " | ".join(tasks) + " |",
        "|---" * (len(tasks) + 1) + "|",
    ]
    for row in rows:
        cells = []
        for t in tasks:
            sec = row["results"]["tasks"][t].get("training_seconds")
            cells.append("reused" if row["eval_only"] else ("-" if sec is None else f"{sec:.0f}"))
        lines.append(f"| {row['variant']} | " + " | ".join(cells) + " |")
    lines += ["", "Variants:", ""]
    lines += [
        f"- **{row['variant']}** (`{row['folder']}/`): " + ("; ".join(row["changes"]) or "the recipe as it is")
        for row in rows
    ]
    failed = [
        (row["variant"], t, s["failed"]) for row in rows for t, s in row["results"]["tasks"].items() if s.get("failed")
    ]
    if failed:
        lines += ["", "Failed tasks:", ""] + [f"- {v} / {t}: {why}" for v, t, why in failed]
    lines += ["", "![ablation](ablation.png)", ""]
    return "\n".join(lines)


def ablation_plot(path: Path, rows: list[dict[str, Any]], tasks: list[str]) -> None:
    """Grouped bars: success per task, one bar per variant, std over runs as error bars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    x = np.arange(len(tasks))
    width = 0.8 / max(1, len(rows))
    fig, ax = plt.subplots(figsize=(max(5.0, 1.3 * len(tasks) + 2), 3.6))
    for i, row in enumerate(rows):
        stats = [row["results"]["tasks"][t] for t in tasks]
        means = [100 * s["success_mean"] if s.get("episodes") else 0.0 for s in stats]
        stds = [100 * s["success_std"] if s.get("episodes") else 0.0 for s in stats]
        ax.bar(x + (i - (len(rows) - 1) / 2) * width, means, width, yerr=stds, capsize=2, label=row["variant"])
    ax.set_xticks(x, tasks, rotation=20)
    ax.set_ylim(0, 100)
    ax.set_ylabel("success (%)")
    ax.legend(fontsize=7, ncol=min(3, len(rows)))
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


SECTION_START = "<!-- foci:section {name} -->"
SECTION_END = "<!-- /foci:section {name} -->"


def write_section(document: Path, name: str, body: str) -> None:
    """Put `body` into `document` between the markers of section `name` (replacing what was
    there, or appended at the end), so a results page is regenerated, never typed."""
    from foci_core.files import write_text_atomic

    start, end = SECTION_START.format(name=name), SECTION_END.format(name=name)
    text = read_results_page(document)
    block = f"{start}\n{body.rstrip()}\n{end}"
    if start in text and end in text:
        head, rest = text.split(start, 1)
        text = head + block + rest.split(end, 1)[1]
    else:
        text = text.rstrip() + ("\n\n" if text.strip() else "") + block + "\n"
    write_text_atomic(document, text)


PAGE_SUFFIXES = (".md", ".markdown")


def read_results_page(document: Path) -> str:
    """The text of a results page ("" for one not written yet), refused in one line when
    `document` is something else: not Markdown, not text, or with section markers cut apart,
    so that writing a section never destroys another file (an ablation.json, say)."""
    from foci_core.errors import DataFileError

    document = Path(document)
    if document.suffix.lower() not in PAGE_SUFFIXES:
        raise DataFileError(
            f"--into {document}: not a results page (expected a Markdown file ending in "
            f"{' or '.join(PAGE_SUFFIXES)}, e.g. docs/RESULTS.md)"
        )
    if not document.exists():
        return ""
    if not document.is_file():
        raise DataFileError(f"--into {document}: a folder, not a results page (a Markdown file)")
    try:
        text = document.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise DataFileError(f"--into {document}: not a results page (not UTF-8 text: {exc.reason})") from None
    starts, ends = text.count("<!-- foci:section "), text.count("<!-- /foci:section ")
    if starts != ends:
        raise DataFileError(
            f"--into {document}: its section markers do not pair up ({starts} openings, {ends} "
            "closings); mend the page before a section is written into it"
        )
    return text


def write_script_section(document: Path, title: str, argv: list[str], body: str) -> None:
    """A benchmark script's output as section `title` of `document`, headed by the command line
    (`python <argv>`) that wrote it, so that it can be run again."""
    import shlex

    command = "python " + " ".join(shlex.quote(a) for a in argv)
    write_section(document, title, f"## {title}\n\nWritten by:\n\n```\n{command}\n```\n\n{body}\n")


def add_section_options(parser: Any, what: str = "the tables") -> None:
    """`--into PAGE --section TITLE` on a benchmark script's argparse parser: where it writes
    `what` as a section of the results page (`write_script_section`)."""
    parser.add_argument("--into", type=Path, help=f"write {what} into this results page (docs/results/<topic>.md) ...")
    parser.add_argument("--section", help="... as the section of this title (with the command that wrote it)")


def section_wanted(parser: Any, args: Any) -> bool:
    """Whether the parsed `args` ask for a results-page section; one given without the other is a
    usage error, reported by `parser` like any other."""
    if (args.into is None) != (args.section is None):
        parser.error("--into and --section go together")
    return args.into is not None


def read_ablation(root: Path) -> dict[str, Any]:
    import json

    from foci_core.errors import DataFileError

    record = root / "ablation.json"
    if not record.is_file():
        raise DataFileError(f"{root}: not an ablation folder (no ablation.json)")
    try:
        data = json.loads(record.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise DataFileError(
            f"{record}: not readable JSON ({type(exc).__name__}); run the ablation again to write it"
        ) from None
    problem = _ablation_problem(data)
    if problem:
        raise DataFileError(
            f"{record}: {problem}; expected the record `foci ablate` writes (run the ablation again to write it)"
        )
    return data


_VARIANT_KEYS = {"variant": str, "folder": str, "eval_only": bool, "changes": list, "results": dict}
_TASK_NUMBERS = ("success_mean", "success_std", "training_seconds", "episode_seconds_median")


def _ablation_problem(data: Any) -> str | None:
    """What is wrong with an ablation record, in a phrase (None: nothing)."""
    if not isinstance(data, dict):
        return f"a JSON {type(data).__name__}, not an object"
    if not isinstance(data.get("tasks"), list) or not all(isinstance(t, str) for t in data["tasks"]):
        return "'tasks' is missing or not a list of task names"
    if not isinstance(data.get("variants"), list):
        return "'variants' is missing or not a list"
    if not isinstance(data.get("command", ""), str):
        return "'command' is not text"
    for i, row in enumerate(data["variants"]):
        if not isinstance(row, dict):
            return f"variants[{i}] is not an object"
        for key, kind in _VARIANT_KEYS.items():
            if not isinstance(row.get(key), kind):
                return f"variants[{i}].{key} is missing or not {kind.__name__}"
        per_task = row["results"].get("tasks")
        if not isinstance(per_task, dict):
            return f"variants[{i}].results.tasks is missing or not an object"
        for task in data["tasks"]:
            stats = per_task.get(task)
            if not isinstance(stats, dict):
                return f"variants[{i}].results.tasks.{task} is missing or not an object"
            episodes = stats.get("episodes", 0)
            if not isinstance(episodes, int) or isinstance(episodes, bool) or episodes < 0:
                return f"variants[{i}].results.tasks.{task}.episodes is {episodes!r}, not a count"
            for key in _TASK_NUMBERS:
                value = stats.get(key)
                if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))):
                    return f"variants[{i}].results.tasks.{task}.{key} is {value!r}, not a number"
            if episodes and not isinstance(stats.get("success_mean"), (int, float)):
                return f"variants[{i}].results.tasks.{task}.success_mean is missing for {episodes} episodes"
            failures = stats.get("failures", {})
            if not isinstance(failures, dict) or not all(isinstance(v, int) for v in failures.values()):
                return f"variants[{i}].results.tasks.{task}.failures is not a mapping of category to count"
    return None


def ablation_section(root: Path, title: str, document: Path, regenerate: str, curve: str | None = None) -> str:
    """The ablation in `root` as a section of the results page `document`: its tables with the
    command that ran it and the one that wrote the section; its plot copied beside the page
    (`docs/results/<section>.png`, beside the topic pages), since run folders are not part of the repository.
    With `curve`, a recipe key, the suite average against that setting follows (`curves`)."""
    import shutil

    data = read_ablation(root)
    # folders written before the groups were recorded take them from the registered tasks
    grounding = data.get("grounding") or grounding_of(data["tasks"])
    markdown = ablation_markdown(data["variants"], data["tasks"], data.get("command", ""), grounding)
    body = markdown.split("\n", 2)[2]  # without its own heading
    slug = re.sub(r"[^a-z0-9]+", "-", title.lower()).strip("-") or "section"
    # topic pages live in docs/results/ beside their figures; the index (docs/RESULTS.md) links into it
    figures = document.parent if document.parent.name == "results" else document.parent / "results"
    link = "" if figures == document.parent else "results/"
    if (root / "ablation.png").is_file():
        figures.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(root / "ablation.png", figures / f"{slug}.png")
        body = body.replace("![ablation](ablation.png)", f"![{title}]({link}{slug}.png)")
    else:
        body = body.replace("![ablation](ablation.png)", "")
    if curve is not None:
        from foci_core.results.curves import curve_file_name, curve_markdown, curve_plot, curve_points

        lines = curve_points(root, data, curve)
        name = f"{slug}-{curve_file_name(curve)}"
        figures.mkdir(parents=True, exist_ok=True)
        curve_plot(figures / name, lines, curve, title)
        body = f"{body.rstrip()}\n\n{curve_markdown(lines, curve)}\n\n![{title}: against {curve}]({link}{name})\n"
    return f"## {title}\n\nWritten by `{regenerate}` from `{root}`.\n\n{body}"
