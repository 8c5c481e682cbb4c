"""The evaluate stage of one or more run folders (the variants of an ablation), on one executor.

For each folder: check what it holds against its seed list (`episodes.plan_episodes`), then hand
every episode not yet done to the executor, all folders together, so that a parallel executor
keeps every worker busy across variants. Rows are appended to each folder's results.jsonl as they
arrive (in whatever order the workers finish); a killed evaluation resumes with nothing lost or
repeated. Each worker's simulator warm-up goes to `<run>/warmups.jsonl`, not into an episode.
"""

from __future__ import annotations

import json
import statistics
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rich.console import Console

from foci_core.cli.console import progress_bar
from foci_core.errors import DataFileError, PluginError, RecipeError
from foci_core.files import atomic_output, read_json_record, write_json_atomic
from foci_core.running import interrupts
from foci_core.running.checkpoints import checkpoint_digest
from foci_core.running.episode_jobs import EpisodeJob, EpisodeOutcome, raise_outcome_error, recipe_key
from foci_core.running.episode_rows import (
    RESULTS_FILE,
    ResultsSink,
    SeedList,
    drop_partial_line,
    plan_episodes,
    read_rows,
)
from foci_core.running.executors import auto_executor, make_executor
from foci_core.running.runfolder import EVALUATED_FILE, WARMUPS_FILE, discard_results, holds_results


@dataclass
class FolderEvaluation:
    """One run folder's part of an evaluation: its pipeline and the checkpoint of each task."""

    pipeline: Any  # foci_core.running.pipeline.Pipeline
    checkpoints: dict[str, Path]
    adopt_parts: bool = False  # a serial evaluation uses the pipeline's parts (their simulator is warm)


def read_warmups(run_dir: Path) -> list[dict[str, Any]]:
    path = run_dir / WARMUPS_FILE
    if not path.is_file():
        return []
    out = []
    # bytes that are not text are a damaged line like any other (errors="replace" keeps it unreadable)
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue  # a line cut short by a kill; warm-ups are timing notes, not results
        if isinstance(row, dict) and isinstance(row.get("seconds"), (int, float)):
            out.append(row)
    return out


def read_evaluated(run_dir: Path) -> dict[str, dict[str, str]]:
    """Task -> {"checkpoint": path, "digest": content digest} of the checkpoints that played the
    folder's rows ({} for a folder from before they were recorded)."""

    path = run_dir / EVALUATED_FILE
    if not path.is_file():
        return {}
    data = read_json_record(path, "pass --fresh to discard the folder's results")
    tasks = data.get("tasks") if isinstance(data, dict) else None
    if not isinstance(tasks, dict) or not all(
        isinstance(v, dict) and isinstance(v.get("digest"), str) for v in tasks.values()
    ):
        raise DataFileError(
            f'{path}: expected {{"tasks": {{TASK: {{"checkpoint": ..., "digest": ...}}}}}}; '
            "pass --fresh to discard the folder's results"
        )
    return tasks


def check_same_checkpoints(
    run_dir: Path, checkpoints: dict[str, Path], rows: list[tuple[int, dict[str, Any]]], record: bool = True
) -> None:
    """Refuse to add rows of one checkpoint to a folder whose rows another played (compared by
    content, so a copied or moved checkpoint is the same one); then (with `record`) record the
    checkpoints."""

    recorded = read_evaluated(run_dir)
    played = {row["task"] for _, row in rows}
    now = {task: {"checkpoint": str(path), "digest": checkpoint_digest(path)} for task, path in checkpoints.items()}
    for task, entry in sorted(now.items()):
        then = recorded.get(task)
        if task in played and then is not None and then["digest"] != entry["digest"]:
            raise RecipeError(
                f"{run_dir} holds results of task '{task}' played by another checkpoint "
                f"({then.get('checkpoint')}, content digest {then['digest']}); {entry['checkpoint']} "
                f"is {entry['digest']}: pass --fresh to discard them, or --out for another folder"
            )
    if record:
        write_json_atomic(run_dir / EVALUATED_FILE, {"format": "foci-evaluated", "tasks": {**recorded, **now}})


def _loads(folder: FolderEvaluation) -> None:
    """Load every checkpoint of `folder` with its policy: what --fresh checks before it
    discards a folder's results (a checkpoint that cannot load leaves them as they were)."""
    policy = folder.pipeline.parts.policy
    for path in folder.checkpoints.values():
        policy.load(Path(path))


def evaluate_folders(folders: list[FolderEvaluation], console: Console) -> None:
    """Run every pending episode of `folders` on the executor the first folder's recipe names
    (`executor.type`, `.workers`, `.address`), writing each folder's rows as they arrive."""
    if not folders:
        return
    jobs: list[EpisodeJob] = []
    for index, folder in enumerate(folders):
        pipeline = folder.pipeline
        recipe, run_dir = pipeline.recipe, pipeline.run_dir
        if pipeline.fresh and holds_results(run_dir):
            _loads(folder)
            discard_results(run_dir)
        results = run_dir / RESULTS_FILE
        drop_partial_line(results)
        rows = read_rows(results)
        check_same_checkpoints(run_dir, folder.checkpoints, rows)
        ev = recipe.model.evaluation
        plan = plan_episodes(
            run_dir,
            recipe.model.tasks,
            SeedList(ev.seed, ev.episodes, ev.runs),
            rows,
            lambda text: console.print(text, highlight=False, markup=False),
        )
        done = {(r["task"], r["run"], r["episode"]) for _, r in rows}
        resolved = recipe.resolved()
        for episode in plan:
            if episode.key in done or episode.task not in folder.checkpoints:
                continue  # done already, or a task that failed before evaluation (no checkpoint)
            jobs.append(
                EpisodeJob(
                    index,
                    resolved,
                    recipe.source,
                    episode.task,
                    episode.run,
                    episode.episode,
                    episode.seed,
                    str(folder.checkpoints[episode.task]),
                    plot=episode.episode in ev.plot_episodes,
                    film=episode.episode in ev.video_episodes,
                )
            )
    settings = folders[0].pipeline.recipe.model.executor
    first = folders[0].pipeline
    # serial: the pipelines' own parts, so a simulator warmed by an earlier stage stays warm
    adopted = {recipe_key(f.pipeline.recipe): f.pipeline.parts for f in folders if f.adopt_parts}
    kind, workers = settings.type, settings.workers
    if kind == "auto":  # the cores where the episodes are enough to pay each worker's warm-up
        kind, workers = auto_executor(len(jobs), settings.workers)
    executor = make_executor(
        kind,
        workers,
        settings.address,
        registry=first.registry,
        adopted=adopted,
        notice=lambda text: console.print(text, style="yellow", highlight=False, markup=False),
    )
    sinks = [ResultsSink(f.pipeline.run_dir / RESULTS_FILE) for f in folders]
    warmups: list[float] = []
    progress = progress_bar(console)
    bars: dict[tuple[int, str], Any] = {}
    successes: dict[tuple[int, str], int] = {}
    label = len(folders) > 1
    try:
        with progress:
            for index, folder in enumerate(folders):
                recipe = folder.pipeline.recipe
                ev = recipe.model.evaluation
                for task in recipe.model.tasks:
                    if task not in folder.checkpoints:
                        continue
                    left = sum(1 for j in jobs if j.folder == index and j.task == task)
                    name = f"{folder.pipeline.run_dir.name}: {task}" if label else task
                    bars[(index, task)] = progress.add_task(
                        f"eval {name}", total=ev.runs * ev.episodes, completed=ev.runs * ev.episodes - left, status=""
                    )
                    successes[(index, task)] = 0
            if jobs:
                console.print(
                    f"evaluating {len(jobs)} episodes on {executor.describe()}", highlight=False, markup=False
                )

            def arrived(outcome: EpisodeOutcome) -> None:
                interrupts.raise_if_interrupted()  # a signal a destructor swallowed stops here
                if outcome.error is not None:
                    raise_outcome_error(outcome)
                job = outcome.job
                run_dir = folders[job.folder].pipeline.run_dir
                if outcome.warmup is not None:
                    warmups.append(outcome.warmup["seconds"])
                    with (run_dir / WARMUPS_FILE).open("a") as log:
                        log.write(json.dumps({**outcome.warmup, "executor": kind}) + "\n")
                if outcome.plot_png is not None:
                    (run_dir / "episodes").mkdir(exist_ok=True)
                    with atomic_output(
                        run_dir / "episodes" / f"{job.task}-run{job.run}-episode{job.episode}.png"
                    ) as tmp:
                        Path(tmp).write_bytes(outcome.plot_png)
                for suffix, data in (outcome.video or {}).items():  # the MP4 and its GIF preview
                    (run_dir / "episodes").mkdir(exist_ok=True)
                    with atomic_output(
                        run_dir / "episodes" / f"{job.task}-run{job.run}-episode{job.episode}{suffix}"
                    ) as tmp:
                        Path(tmp).write_bytes(data)
                row = outcome.row
                if row is None:  # an outcome without a row or an error is a worker's bug
                    raise PluginError(f"episode {job.task} seed {job.seed} came back without a result")
                sinks[job.folder].write(row)
                key = (job.folder, job.task)
                successes[key] += int(row["success"])
                progress.update(bars[key], advance=1, status=f"{successes[key]} new successes")

            executor.run(jobs, arrived)
    finally:
        for sink in sinks:
            sink.close()
        executor.close()
    if warmups:
        console.print(
            f"simulator warm-up: {statistics.median(warmups):.1f} s median over {len(warmups)} "
            "worker(s), paid once per worker and in no episode's seconds",
            highlight=False,
            markup=False,
        )
