"""A worker process that dies under an episode: the local pool reruns what was running in a new
worker and loses or repeats nothing; an episode that kills its worker every time is stopped with
a one-line error naming it. The workers here are real spawned processes killed by a real
signal; only what they run is small (no simulator)."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

from foci_core.errors import EnvironmentProblem
from foci_core.running.executors import MAX_WORKER_DEATHS, EpisodeJob, EpisodeOutcome, LocalExecutor


def _dies_on_cue(job: EpisodeJob) -> EpisodeOutcome:
    """Runs in a worker process: `dies-once` kills its process the first time (a mark in the
    folder named by the job's `source` remembers), `always-dies` every time."""
    mark = Path(job.source) / f"{job.task}-{job.seed}"
    if job.task == "always-dies" or (job.task == "dies-once" and not mark.exists()):
        mark.touch()
        os.kill(os.getpid(), signal.SIGKILL)
    time.sleep(0.2)  # long enough that the other worker is mid-episode when one dies
    return EpisodeOutcome(job, row={"run": job.run, "episode": job.episode, "seed": job.seed})


def _jobs(tmp_path: Path, tasks: list[str]) -> list[EpisodeJob]:
    checkpoint = tmp_path / "checkpoint"
    checkpoint.mkdir(exist_ok=True)
    return [
        EpisodeJob(0, {}, str(tmp_path), task, 0, episode, 100 + episode, str(checkpoint))
        for episode, task in enumerate(tasks)
    ]


def _run(tmp_path: Path, tasks: list[str]):
    executor = LocalExecutor(2, runner=_dies_on_cue)
    notices: list[str] = []
    executor.notice = notices.append
    seeds: list[int] = []
    try:
        executor.run(_jobs(tmp_path, tasks), lambda outcome: seeds.append(outcome.row["seed"]))
    finally:
        executor.close()
    return seeds, notices


def test_an_episode_that_killed_its_worker_is_run_again_and_nothing_is_lost_or_repeated(tmp_path):
    tasks = ["fine"] * 3 + ["dies-once"] + ["fine"] * 4
    seeds, notices = _run(tmp_path, tasks)
    assert sorted(seeds) == [100 + i for i in range(len(tasks))]  # each once
    assert (tmp_path / "dies-once-103").exists()  # it did die, and was then run again
    assert any("killed by SIGKILL" in n and "dies-once seed 103" in n for n in notices), notices
    # the bystander running beside it died with the pool; it is rerun too, and not blamed twice
    assert len(notices) <= 2


def test_an_episode_that_kills_every_worker_stops_with_a_line_naming_it(tmp_path):
    tasks = ["fine", "fine", "always-dies", "fine"]
    delivered: list[int] = []
    executor = LocalExecutor(2, runner=_dies_on_cue)
    try:
        with pytest.raises(EnvironmentProblem) as info:
            executor.run(_jobs(tmp_path, tasks), lambda outcome: delivered.append(outcome.row["seed"]))
    finally:
        executor.close()
    message = str(info.value)
    assert "always-dies seed 102" in message and f"{MAX_WORKER_DEATHS} times" in message
    assert "\n" not in message
    # what finished before it is handed over; the one running beside it may have died with it
    assert delivered and set(delivered) <= {100, 101, 103}


@pytest.mark.slow
def test_a_ray_actor_that_died_is_replaced_and_its_episode_run_again(tmp_path):
    pytest.importorskip("ray")
    from foci_core.running.executors import RayExecutor

    executor = RayExecutor(2, runner=_dies_on_cue)
    notices: list[str] = []
    executor.notice = notices.append
    tasks = ["fine", "dies-once", "fine", "fine"]
    seeds: list[int] = []
    try:
        executor.run(_jobs(tmp_path, tasks), lambda outcome: seeds.append(outcome.row["seed"]))
    finally:
        executor.close()
    assert sorted(seeds) == [100, 101, 102, 103]
    assert (tmp_path / "dies-once-101").exists()
    assert len(notices) == 1 and "dies-once seed 101" in notices[0], notices
