"""Training several tasks at once: a pool of spawned processes on this machine, each training
one task's checkpoint as the pipeline would in its own process.

A checkpoint does not depend on where it was trained: every training seeds its own generators
and computes on one thread, so a task trained in a worker gets the weights it gets in the main
process (tests/test_training_pool.py checks this bit for bit). The pool only shares out the
tasks; what a worker does with one is the pipeline's own `train_task`, on a pipeline of the
parent's class built in the worker from the job.
"""

from __future__ import annotations

import functools
import io
import os
import traceback
from collections.abc import Callable
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rich.console import Console

from foci_core.cli.console import progress_bar
from foci_core.errors import FociError
from foci_core.plugins.registry import get_registry
from foci_core.recipes.recipe import build_recipe
from foci_core.running import interrupts
from foci_core.running.executors import init_worker_process


@dataclass(frozen=True)
class TrainingJob:
    """One task to train: everything a worker needs, as plain data."""

    recipe: dict[str, Any]  # the resolved recipe
    source: str
    run_dir: str
    demos_dir: str
    fresh: bool
    task: str
    segmented: bool  # the task's segments record was made in this run (so `fresh` does not remake it)


@dataclass(frozen=True)
class TrainingOutcome:
    job: TrainingJob
    checkpoint: str | None = None
    error: tuple[str, str] | None = None  # (FociError subclass name or "bug", message or traceback)


def training_workers(executor_type: str, workers: int, tasks: int, cores: int | None = None) -> int:
    """How many processes train `tasks` tasks: one per core (at most `workers` where the recipe's
    executor names a number), never more than the tasks; 1 (this process) for the `serial`
    executor, and for `ray`, whose workers may be on machines that do not see the run folder."""
    if executor_type in ("serial", "ray"):
        return 1
    cores = cores or os.cpu_count() or 1
    return max(1, min(workers or cores, cores, tasks))


def train_in_pool(
    jobs: list[TrainingJob],
    workers: int,
    runner: Callable[[TrainingJob], TrainingOutcome],
    done: Callable[[TrainingOutcome], None],
) -> None:
    """Run every job on `workers` spawned processes; call `done` here with each outcome as it
    arrives. An interrupt stops the workers at once: a checkpoint left unfinished has no DONE
    marker, so the next run trains it again."""
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    # spawned, not forked: a fork would copy this process's SAPIEN and torch state
    pool = ProcessPoolExecutor(
        workers, mp_context=multiprocessing.get_context("spawn"), initializer=init_worker_process
    )
    processes: list[Any] = []
    try:
        pending = {pool.submit(runner, job) for job in jobs}
        processes = list((getattr(pool, "_processes", None) or {}).values())
        for process in processes:  # a second Ctrl-C ends them with the command
            interrupts.register_child(process)
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                done(future.result())
    except BaseException:
        for process in processes:  # a training may run for minutes: not waited for
            process.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    finally:
        for process in processes:
            interrupts.forget_child(process)
    pool.shutdown()


def train_elsewhere(pipeline: Any, tasks: list[str], workers: int) -> dict[str, FociError]:
    """Train `tasks` of `pipeline` (a `Pipeline`) on `workers` processes, with a progress bar
    on its console; the tasks that failed, with their errors (the pipeline records them). A
    bug in a worker stops the training with its traceback."""
    jobs = [
        TrainingJob(
            pipeline.recipe.resolved(),
            pipeline.recipe.source,
            str(pipeline.run_dir),
            str(pipeline.demos_dir),
            pipeline.fresh,
            name,
            name in pipeline._segmented,
        )
        for name in tasks
    ]
    failures: dict[str, FociError] = {}
    with progress_bar(pipeline.console, transient=False) as progress:
        bar = progress.add_task(f"training {len(jobs)} tasks on {workers} processes", total=len(jobs), status="")

        def finished(outcome: TrainingOutcome) -> None:
            name = outcome.job.task
            if outcome.error is not None and outcome.error[0] == "bug":
                raise FociError(f"training {name} failed in a worker process:\n{outcome.error[1]}")
            if outcome.error is not None:
                failures[name] = FociError(outcome.error[1])
            else:
                pipeline._trained.add(name)
            progress.update(bar, advance=1, status=f"{name} {'failed' if outcome.error else 'trained'}")

        train_in_pool(jobs, workers, functools.partial(run_training_job, type(pipeline)), finished)
    return failures


def run_training_job(pipeline_class: type, job: TrainingJob) -> TrainingOutcome:
    """A job in its worker process: a pipeline of the parent's class trains the task (its
    terminal output, progress bars and all, kept out of the parent's)."""
    registry = get_registry()
    with redirect_stdout(io.StringIO()), redirect_stderr(io.StringIO()):
        pipeline = pipeline_class(
            build_recipe(job.recipe, job.source, registry=registry),
            Path(job.run_dir),
            fresh=job.fresh,
            demos_dir=Path(job.demos_dir),
            console=Console(quiet=True),
            registry=registry,
        )
        if job.segmented:  # made by the parent in this run: `fresh` does not make it again
            pipeline._segmented.add(job.task)
        try:
            return TrainingOutcome(job, checkpoint=pipeline.train_task(registry.task(job.task).spec))
        except FociError as exc:
            return TrainingOutcome(job, error=(type(exc).__name__, str(exc)))
        except Exception:  # noqa: BLE001 (a bug: its traceback goes back to the parent)
            return TrainingOutcome(job, error=("bug", traceback.format_exc()))
        finally:
            pipeline.parts.close()
