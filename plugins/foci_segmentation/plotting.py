"""Figures: the segmentation figure (signals, change points, interval, one panel per subtask)
and the penalty-calibration figure. Matplotlib with the Agg backend (no display needed)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from foci_core.types import Demo, InteractionSegment, TaskSpec

from .signals import DemoSignals, subtask_signals
from .subtasks import subtask_windows

# The paper's colours: v blue, w green, d cyan, combined purple, interval yellow.
_COLOURS = {"v": "tab:blue", "w": "tab:green", "d": "c", "S": "purple"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_segmentation(demo: Demo, task: TaskSpec, segments: Sequence[InteractionSegment], path: Path) -> Path:
    plt = _pyplot()
    windows = subtask_windows(demo, task)
    kinematics = DemoSignals.of(demo)
    fig, axes = plt.subplots(len(windows), 1, figsize=(11, 2.8 * len(windows)), squeeze=False)
    for ax, window, seg in zip(axes[:, 0], windows, segments):
        sig = subtask_signals(demo, task, window, kinematics)
        t, s = sig.frames, sig.stacked
        ax.axvspan(
            seg.t_start, seg.t_goal, color="gold", alpha=0.35, lw=0, label=f"interval [{seg.t_start}, {seg.t_goal}]"
        )
        ax.plot(t, s[:, 0], color=_COLOURS["v"], lw=1.2, label="linear speed v")
        ax.plot(t, s[:, 1], color=_COLOURS["w"], lw=1.2, label="angular speed ω")
        ax.plot(t, s[:, 2], color=_COLOURS["d"], lw=1.2, label="distance d")
        ax.plot(t, sig.combined, color=_COLOURS["S"], lw=2.0, label="combined |S|/√3")
        for k, cp in enumerate(seg.change_points):
            ax.axvline(cp, color="k", ls="--", lw=1.0, label="change point" if k == 0 else None)
        ax.set_xlim(window.start, window.goal)
        ax.set_ylim(-0.03, 1.05)
        ax.set_ylabel("normalised")
        ax.set_title(
            f"{task.name} seed {demo.seed}, subtask {seg.subtask_index} ({seg.kind.value}: "
            f"{seg.source} → {seg.target}), segmenter {seg.segmenter}",
            fontsize=10,
        )
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    axes[-1, 0].set_xlabel("frame (control step)")
    return _saved(fig, path, plt)


def plot_calibration(result: dict[str, Any], path: Path) -> Path:
    plt = _pyplot()
    values, parameter = result["values"], result["parameter"]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    panels = [
        ("translation_cm", "(a) segment translation std (cm)"),
        ("rotation_deg", "(b) segment rotation std (deg)"),
        ("interval_fraction", "(c) interval length / subtask, and score"),
    ]
    for ax, (key, title) in zip(axes, panels):
        for t in result["tasks"]:
            ys = [r[key] for r in t["sweep"]]
            if all(y is not None for y in ys):
                ax.plot(values, ys, marker="o", ms=3, lw=1, label=t["task"])
        ax.set_title(title, fontsize=10)
        ax.set_xlabel(parameter)
    axes[2].plot(values, result["mean_score"], color="k", lw=2, marker="s", ms=4, label="mean score")
    in_use = result.get("in_use")  # {"value", "from"}: what the recipes segment with
    marks = [(result["best_value"], {"color": "r", "ls": "--", "lw": 1}, f"best {parameter} {result['best_value']}")]
    if in_use is not None:
        used = f"in use {in_use['value']} ({in_use['from']})"
        marks.append((in_use["value"], {"color": "tab:blue", "ls": ":", "lw": 1.5}, used))
    for ax in axes:  # each mark on every panel, named in the last one's legend
        for value, style, label in marks:
            ax.axvline(value, **style, label=label if ax is axes[2] else None)
    axes[2].legend(fontsize=7)
    axes[0].legend(fontsize=7)
    title = f"{parameter} calibration: best {parameter} = {result['best_value']}"
    if in_use is not None:
        title += f"; {in_use['from']} uses {parameter} = {in_use['value']}"
    fig.suptitle(title, fontsize=11)
    return _saved(fig, path, plt)


def _saved(fig, path: Path, plt) -> Path:
    """`fig` laid out and written to `path` (its folder made), then closed."""
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
