"""An ablation's record (ablation.json), read back and checked, and drawn as tables and a plot: one row a
variant, one column a task, with the suite average and the failure counts."""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from foci_core.errors import DataFileError
from foci_core.files import read_json_record
from foci_core.results.curves import curve_file_name, curve_markdown, curve_plot, curve_points
from foci_core.results.report import save_figure
from foci_core.results.suite import grounding_of, group_means, suite_mean

BASE = "base"  # the variant every other is compared with
FAILURES = ("pose_estimate", "planning", "grasp", "execution")


def _cell(s: Mapping[str, Any]) -> str:
    if s.get("failed"):
        return "failed"
    if not s.get("episodes"):
        return "-"
    return f"{100 * s['success_mean']:.1f} ± {100 * s['success_std']:.1f}"


def _table(title: str, header: list[str], body: list[list[str]]) -> list[str]:
    """A Markdown table under its title line."""
    rows = ["| " + " | ".join(cells) + " |" for cells in body]
    return [title, "", "| " + " | ".join(header) + " |", "|---" * len(header) + "|", *rows]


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
    success = []
    for row in rows:
        mean = suite_mean(row)
        by_group = group_means(row, grounding)
        cells = [_cell(row["results"]["tasks"][t]) for t in tasks] + ["-" if mean is None else f"{100 * mean:.1f}"]
        cells += ["-" if (g_mean := by_group.get(g)) is None else f"{100 * g_mean:.1f}" for g in groups]
        if relative:
            cells.append(
                "-" if mean is None or base is None or row["folder"] == BASE else f"{100 * (mean - base) / base:+.1f} %"
            )
        success.append([row["variant"], *cells])
    header = ["variant", *tasks, "average", *(f"{g} average" for g in groups), *relative]
    lines += _table("Success % (mean ± std over runs):", header, success)
    failures = []
    for row in rows:
        stats = row["results"]["tasks"].values()
        episodes = sum(s.get("episodes", 0) for s in stats)
        counts = {f: sum(s.get("failures", {}).get(f, 0) for s in stats) for f in FAILURES}
        wins = sum(round(s.get("success_mean", 0) * s.get("episodes", 0)) for s in stats if s.get("episodes"))

        def pct(n: int, episodes: int = episodes) -> str:
            return f"{100 * n / episodes:.1f}" if episodes else "-"

        failures.append([row["variant"], str(episodes), pct(wins), *(pct(counts[f]) for f in FAILURES)])
    title = "Failure categories, % of each variant's episodes:"
    lines += ["", *_table(title, ["variant", "episodes", "success", *FAILURES], failures)]
    training = []
    for row in rows:
        cells = []
        for t in tasks:
            sec = row["results"]["tasks"][t].get("training_seconds")
            cells.append("reused" if row["eval_only"] else ("-" if sec is None else f"{sec:.0f}"))
        training.append([row["variant"], *cells])
    lines += ["", *_table("Training time (s) per task:", ["variant", *tasks], training)]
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
    save_figure(fig, path, dpi=120)


def read_ablation(root: Path) -> dict[str, Any]:
    record = root / "ablation.json"
    if not record.is_file():
        raise DataFileError(f"{root}: not an ablation folder (no ablation.json)")
    data = read_json_record(record, "run the ablation again to write it")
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
        lines = curve_points(root, data, curve)
        name = f"{slug}-{curve_file_name(curve)}"
        figures.mkdir(parents=True, exist_ok=True)
        curve_plot(figures / name, lines, curve, title)
        body = f"{body.rstrip()}\n\n{curve_markdown(lines, curve)}\n\n![{title}: against {curve}]({link}{name})\n"
    return f"## {title}\n\nWritten by `{regenerate}` from `{root}`.\n\n{body}"
