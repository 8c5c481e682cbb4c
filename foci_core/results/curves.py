"""An ablation's suite average against one recipe setting, as a curve: the data-efficiency curve
(success against `demos.count`, one line per policy) and any other sweep of a numeric setting.

Each variant's value of the setting is read from the resolved recipe in its folder, so the base
counts with the value its recipe has. Variants are grouped into lines by their other changes
(`policy=keyframe-bc` and `policy.type=keyframe-bc` are the same line); the base and the
variants that change only the setting make the line "base".
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from foci_core.errors import DataFileError
from foci_core.plugins.registry import PART_KINDS
from foci_core.recipes.recipe_files import safe_load_bounded
from foci_core.results.report import save_figure
from foci_core.results.suite import suite_mean

BASE_LINE = "base"
_NOTES = (" settings it does not accept dropped:", "evaluation only:")  # changes that name no setting


def _setting(recipe: dict[str, Any], key: str, where: Path) -> float:
    value: Any = recipe
    for part in key.split("."):
        if not isinstance(value, dict) or part not in value:
            raise DataFileError(f"{where}: the recipe has no setting '{key}'")
        value = value[part]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise DataFileError(f"{where}: '{key}' is {value!r}, not a number; a curve needs a numeric setting")
    return float(value)


def _line(changes: list[str], key: str) -> str:
    kept = []
    for change in changes:
        if any(note in change for note in _NOTES):
            continue
        name, _, value = change.partition("=")
        name = name.strip()
        if name == key:
            continue
        if name in PART_KINDS:  # `--policy X` and `policy.type=X` swap the same part
            name = f"{name}.type"
        kept.append(f"{name}={value.strip()}")
    return "; ".join(kept) or BASE_LINE


def curve_points(root: Path, data: dict[str, Any], key: str) -> dict[str, list[tuple[float, float, str]]]:
    """line -> [(setting value, suite average success in %, variant label)], by value."""

    lines: dict[str, list[tuple[float, float, str]]] = {}
    for row in data["variants"]:
        recipe_file = root / row["folder"] / "recipe.yaml"
        if not recipe_file.is_file():
            raise DataFileError(f"{recipe_file}: missing; the curve reads each variant's value of '{key}' from it")
        x = _setting(safe_load_bounded(recipe_file.read_text(encoding="utf-8")) or {}, key, recipe_file)
        mean = suite_mean(row)
        if mean is None:
            continue  # nothing evaluated yet
        lines.setdefault(_line(row.get("changes", []), key), []).append((x, 100 * mean, row["variant"]))
    for points in lines.values():
        points.sort()
    return lines


def curve_markdown(lines: dict[str, list[tuple[float, float, str]]], key: str) -> str:
    xs = sorted({x for points in lines.values() for x, _, _ in points})
    out = [
        f"Suite average success % against `{key}`:",
        "",
        "| line | " + " | ".join(f"{key} = {x:g}" for x in xs) + " |",
        "|---" * (len(xs) + 1) + "|",
    ]
    for name, points in lines.items():
        at = {x: y for x, y, _ in points}
        out.append(f"| {name} | " + " | ".join(f"{at[x]:.1f}" if x in at else "-" for x in xs) + " |")
    return "\n".join(out)


def curve_plot(path: Path, lines: dict[str, list[tuple[float, float, str]]], key: str, title: str = "") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.2, 3.6))
    for name, points in lines.items():
        ax.plot([x for x, _, _ in points], [y for _, y, _ in points], marker="o", label=name)
    xs = sorted({x for points in lines.values() for x, _, _ in points})
    ax.set_xticks(xs, [f"{x:g}" for x in xs])
    ax.set_ylim(0, 100)
    ax.set_xlabel(key)
    ax.set_ylabel("suite average success (%)")
    if title:  # a section's title is often longer than the plot is wide
        import textwrap

        ax.set_title("\n".join(textwrap.wrap(title, 70)), fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    save_figure(fig, path, dpi=120)
    return path


def curve_file_name(key: str) -> str:
    return "curve-" + (re.sub(r"[^a-z0-9]+", "-", key.lower()).strip("-") or "setting") + ".png"
