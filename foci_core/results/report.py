"""report.md and its plots, from the summary of a run's results."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from foci_core.files import atomic_output, write_text_atomic
from foci_core.recipes.recipe import Recipe
from foci_core.results.suite import grounding_of, group_means


def _fmt(mean: float | None, std: float | None) -> str:
    if mean is None or std is None or mean != mean:  # no episodes
        return "-"
    return f"{100 * mean:.1f} ± {100 * std:.1f}"


def success_plot(path: Path, summary: dict[str, Any], title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(summary["tasks"])

    def percent(value: float | None) -> float:
        return float("nan") if value is None else 100 * value  # no episodes: no bar

    means = [percent(summary["tasks"][n]["success_mean"]) for n in names]
    stds = [percent(summary["tasks"][n]["success_std"]) for n in names]
    fig, ax = plt.subplots(figsize=(max(4, 1.2 * len(names) + 2), 3.2))
    ax.bar(names, means, yerr=stds, capsize=4, color="#4c72b0")
    ax.set_ylim(0, 100)
    ax.set_ylabel("success (%)")
    ax.set_title(title)
    ax.tick_params(axis="x", rotation=20)
    save_figure(fig, path, dpi=120)


def save_figure(fig: Any, path: Path, dpi: int) -> None:
    """Laid out, written atomically (an interrupted plot leaves the old picture), then freed."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=dpi)
    plt.close(fig)


def group_rows(summary: dict[str, Any]) -> list[str]:
    """Rows of the report's table under its tasks: each grounding group's average success
    (`TaskSpec.grounding_difficulty`, equal weight per task), where the run has tasks of both."""

    grounding = grounding_of(summary["tasks"])
    means = group_means({"results": summary}, grounding)
    if len(means) < 2:
        return []
    rows = []
    for group, mean in means.items():
        names = [t for t, g in grounding.items() if g == group]
        episodes = sum(summary["tasks"][t].get("episodes", 0) for t in names)
        cell = "-" if mean is None else f"{100 * mean:.1f}"
        count = f"{len(names)} task" + ("s" if len(names) > 1 else "")
        rows.append(f"| *{group} average* ({count}) | {cell} | {episodes} | |")
    return rows


def write_report(run_dir: Path, recipe: Recipe, summary: dict[str, Any]) -> Path:
    lines = [f"# Foci run: {recipe.name}", ""]
    lines.append("| task | success % (mean ± std over runs) | episodes | failures |")
    lines.append("|---|---|---|---|")
    for name, t in summary["tasks"].items():
        failures = ", ".join(f"{k}: {v}" for k, v in sorted(t["failures"].items())) or "none"
        if t.get("failed"):  # the task stopped before its episodes; the others went on
            failures = f"task failed in {t['failed']}"
        lines.append(f"| {name} | {_fmt(t['success_mean'], t['success_std'])} | {t['episodes']} | {failures} |")
    lines += group_rows(summary)
    warm = [w for t in summary["tasks"].values() for w in t.get("warmup_seconds") or []]
    if warm:
        mid = sorted(warm)[len(warm) // 2]
        lines += [
            "",
            f"Simulator warm-up: {mid:.1f} s median over {len(warm)} evaluation worker(s) "
            "(`warmups.jsonl`), paid once per worker and counted in no episode's seconds.",
        ]
    lines += ["", "## Parts", "", "| part | plugin | distribution | version |", "|---|---|---|---|"]
    for kind, p in recipe.parts.items():
        lines.append(f"| {kind} | {p.name} | {p.distribution} | {p.version} |")
    if any(t["episodes"] for t in summary["tasks"].values()):
        success_plot(run_dir / "success.png", summary, recipe.name)
        lines += ["", "![success](success.png)"]
    plots = sorted((run_dir / "episodes").glob("*.png")) if (run_dir / "episodes").is_dir() else []
    if plots:
        lines += ["", "## Episodes: predicted waypoints against the executed TCP path", ""]
        lines += [f"![{p.stem}](episodes/{p.name})" for p in plots]
    videos = sorted((run_dir / "episodes").glob("*.mp4")) if (run_dir / "episodes").is_dir() else []
    if videos:
        lines += ["", "## Episode videos (click a preview for the MP4)", ""]
        lines += [
            f"[![{v.stem}](episodes/{v.stem}.gif)](episodes/{v.name})"
            if v.with_suffix(".gif").is_file()
            else f"[{v.stem}](episodes/{v.name})"
            for v in videos
        ]
    lines += [
        "",
        "The resolved recipe is in `recipe.yaml`, versions in `versions.json`, one line per "
        "episode in `results.jsonl`.",
    ]
    path = run_dir / "report.md"
    write_text_atomic(path, "\n".join(lines) + "\n")
    return path


def episode_plot(path: Path, clouds: dict[str, Any], executed: Any, predicted: list, title: str) -> None:
    """Executed TCP path (line) against the predicted waypoints (dots) over the object clouds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    for name, points in clouds.items():
        points = np.asarray(points)
        if len(points):
            step = max(1, len(points) // 1500)
            ax.scatter(*points[::step].T, s=1, alpha=0.4, label=name)
    executed = np.asarray(executed)
    ax.plot(*executed.T, color="black", lw=1.5, label="executed TCP")
    for i, segment in enumerate(predicted):
        seg = np.asarray(segment).reshape(-1, 3)
        ax.plot(*seg.T, "o--", ms=4, color="tab:red", label="predicted" if i == 0 else None)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(title)
    ax.legend(loc="upper left", fontsize=7)
    save_figure(fig, path, dpi=110)


def write_video(stem: Path, frames: list[Any], fps: float) -> list[Path]:
    """`stem`.mp4 (H.264 through imageio's ffmpeg) and a smaller `stem`.gif preview (half size,
    at most 8 frames per second) of an episode's frames; [] when there are none."""
    import imageio.v2 as imageio
    import numpy as np

    if not frames or fps <= 0:
        return []
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    mp4, gif = stem.with_suffix(".mp4"), stem.with_suffix(".gif")
    with imageio.get_writer(
        mp4, fps=fps, codec="libx264", quality=7, macro_block_size=16, ffmpeg_log_level="error"
    ) as writer:
        for frame in frames:
            writer.append_data(np.asarray(frame, np.uint8))
    step = max(1, int(round(fps / 8.0)))
    preview = [np.asarray(f, np.uint8)[::2, ::2] for f in frames[::step]]
    imageio.mimsave(gif, preview, duration=1000.0 * step / fps, loop=0)
    return [mp4, gif]
