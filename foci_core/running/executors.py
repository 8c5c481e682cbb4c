"""Where evaluation episodes run: `serial` (this process), `local` (a process pool over this
machine's cores) or `ray` (Ray actors on a cluster, or on a local Ray instance).

Every executor runs the same `EpisodeWorker` (foci_core.running.episode_jobs), so a parallel
evaluation gives, episode by episode, the rows a serial one gives. Workers send rows (and
episode plots) back to the process that started the evaluation, which alone writes the run
folder: Ray workers on other machines need no shared file system.
"""

from __future__ import annotations

import abc
import os
import signal
from collections.abc import Callable
from pathlib import Path
from typing import Any

from foci_core.errors import EnvironmentProblem, FociError
from foci_core.running import interrupts
from foci_core.running.episode_jobs import EpisodeJob, EpisodeOutcome, EpisodeWorker, PackedFolder

EXECUTORS = ("auto", "serial", "local", "ray")
# `auto`: a local pool where each worker gets at least this many episodes, else serial. Every
# worker pays its own simulator warm-up (20-35 s with SwiftShader, two at once on two cores), which
# a second worker wins back only over dozens of episodes (docs/results/executors.md: slower on 12,
# faster on 48 in a fresh `foci eval`); in `foci run` the serial evaluation keeps the demo stage's
# warm simulator, and the quickstart's 75 episodes on two fresh workers took longer than serially.
AUTO_EPISODES_PER_WORKER = 48


def auto_executor(episodes: int, workers: int = 0, cores: int | None = None) -> tuple[str, int]:
    """(executor, workers) that `auto` stands for on `episodes` pending episodes: `local` with one
    worker per core (at most `workers` when that is set, and no more than give each worker
    AUTO_EPISODES_PER_WORKER episodes) where that makes two or more, else `serial`."""
    cores = cores or os.cpu_count() or 1
    n = min(workers or cores, cores, episodes // AUTO_EPISODES_PER_WORKER)
    return ("local", n) if n >= 2 else ("serial", 0)


# ---------------------------------------------------------------------------- executors

Done = Callable[[EpisodeOutcome], None]


class EpisodeExecutor(abc.ABC):
    name = ""
    # where an executor says what it did about a dead worker (the evaluation's console)
    notice: Callable[[str], None] = staticmethod(lambda text: None)

    @abc.abstractmethod
    def run(self, jobs: list[EpisodeJob], done: Done) -> None:
        """Run every job; call `done` in this process with each outcome as it arrives."""

    def describe(self) -> str:
        return self.name

    def close(self) -> None:
        """Stop the workers."""


class SerialExecutor(EpisodeExecutor):
    """One episode after another in this process (with the pipeline's own parts, so a
    simulator warmed by an earlier stage is not warmed again)."""

    name = "serial"

    def __init__(self, registry=None, adopted: dict[str, Any] | None = None):
        self.worker = EpisodeWorker(registry, adopted, label="serial")

    def run(self, jobs: list[EpisodeJob], done: Done) -> None:
        for job in jobs:
            done(self.worker.run(job))

    def close(self) -> None:
        self.worker.close()


# one worker per pool process, kept between jobs
_POOL_WORKER: EpisodeWorker | None = None
# parallelism comes from the processes: each computes on one thread (unless the user says otherwise)
_ONE_THREAD = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}


def init_worker_process() -> None:
    """Set up a spawned pool process: one compute thread, Ctrl-C left to the parent, and an end
    with the parent."""
    import signal

    for name, value in _ONE_THREAD.items():  # before numpy or torch is imported in this process
        os.environ.setdefault(name, value)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    _end_with_parent()


def _end_with_parent() -> None:
    """Linux: this worker gets SIGTERM when the process that started it ends, however it ends
    (even killed outright, when it can clean up nothing), so no worker outlives an evaluation."""
    import ctypes
    import signal
    import sys

    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        PR_SET_PDEATHSIG = 1
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    except (OSError, AttributeError):
        return
    if os.getppid() == 1:  # the parent ended before the request took effect
        os._exit(0)


def _pool_run(job: EpisodeJob) -> EpisodeOutcome:
    global _POOL_WORKER
    if _POOL_WORKER is None:
        _POOL_WORKER = EpisodeWorker()
    return _POOL_WORKER.run_caught(job)


# A worker process can die under an episode: a native library's crash (libOpen3D segfaulted
# once in 2700 episodes of a study, and not again when the episode was run alone). The episode
# is then run again in a new worker; one that kills its worker this often is stopped with a
# one-line error instead, the rows before it being saved already.
MAX_WORKER_DEATHS = 3


class WorkerDeaths:
    """How often each episode was running when its worker died."""

    def __init__(self, notice: Callable[[str], None]):
        self.notice = notice
        self.counts: dict[tuple[int, str, int, int], int] = {}

    def record(self, job: EpisodeJob, how: str) -> None:
        key = (job.folder, job.task, job.run, job.episode)
        self.counts[key] = self.counts.get(key, 0) + 1
        if self.counts[key] >= MAX_WORKER_DEATHS:
            raise EnvironmentProblem(
                f"episode {job.task} seed {job.seed} (run {job.run}) killed its worker process "
                f"{self.counts[key]} times ({how}); the rows before it are saved, and the same command resumes"
            )
        self.notice(
            f"a worker process died ({how}) while running {job.task} seed {job.seed}; running it again in a new worker"
        )


def _death_of(processes: list[Any]) -> str:
    """How a pool's process ended, as far as its exit code tells."""
    import time

    # The pool's own thread joins its processes too, and a wait of ours can lose the race for a
    # child's status (then its exit code reads None for a moment): read them again until all are
    # known or a few seconds have passed.
    deadline = time.monotonic() + 5
    while True:
        codes = [process.exitcode for process in processes]
        for code in codes:  # the pool ends the others with SIGTERM; the first that died tells why
            if code not in (None, 0, -signal.SIGTERM):
                if code < 0:
                    try:
                        return f"killed by {signal.Signals(-code).name}"
                    except ValueError:
                        pass
                return f"exit code {code}"
        if None not in codes or time.monotonic() > deadline:
            return "its process ended"
        time.sleep(0.05)


class LocalExecutor(EpisodeExecutor):
    """A pool of worker processes on this machine, one per core unless told otherwise.

    At most one episode per worker is handed over at a time, so that when a worker dies the
    episodes that were running are known. They are run again in a new pool, one at a time
    (a bystander is then not blamed), and the others follow in parallel as before."""

    name = "local"

    def __init__(self, workers: int = 0, runner: Callable[[EpisodeJob], EpisodeOutcome] | None = None):
        self.workers = workers or os.cpu_count() or 1
        self.runner = runner or _pool_run  # a module-level function: the pool pickles it by name
        self._pool = None

    def describe(self) -> str:
        return f"local ({self.workers} worker processes)"

    def _started_pool(self):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        if self._pool is None:
            # spawned, not forked: a fork would copy this process's SAPIEN and torch state
            self._pool = ProcessPoolExecutor(
                self.workers, mp_context=multiprocessing.get_context("spawn"), initializer=init_worker_process
            )
        return self._pool

    def run(self, jobs: list[EpisodeJob], done: Done) -> None:
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        queue = list(jobs)
        suspects: list[EpisodeJob] = []  # running when a worker died: rerun one at a time
        deaths = WorkerDeaths(self.notice)
        try:
            while queue or suspects:
                pool = self._started_pool()
                running: dict[Any, EpisodeJob] = {}
                lost: list[EpisodeJob] = []
                while (queue or suspects or running) and not lost:
                    limit = 1 if suspects else self.workers
                    while len(running) < limit and (queue or suspects):
                        source = suspects if suspects else queue
                        job = source.pop(0)
                        try:
                            running[pool.submit(self.runner, job)] = job
                        except BrokenProcessPool:  # it broke since the last wait: not this job's doing
                            source.insert(0, job)
                            break
                    if not running:  # broke with nothing running: a new pool, no one blamed
                        self._terminate()
                        break
                    processes = list((getattr(pool, "_processes", None) or {}).values())
                    for process in processes:  # a second Ctrl-C ends them with this process
                        interrupts.register_child(process)
                    finished, _ = wait(list(running), return_when=FIRST_COMPLETED)
                    for future in finished:
                        job = running.pop(future)
                        try:
                            outcome = future.result()
                        except BrokenProcessPool:
                            lost.append(job)
                            continue
                        done(outcome)
                if lost:
                    # every episode still running died with the pool; a finished one came back
                    lost += [job for future, job in running.items() if not _came_back(future, done)]
                    how = _death_of(processes)
                    self._terminate()
                    for job in lost:
                        deaths.record(job, how)
                    suspects = lost + suspects
        except BaseException:
            self._terminate()
            raise

    def _terminate(self) -> None:
        if self._pool is not None:
            processes = list((getattr(self._pool, "_processes", None) or {}).values())
            for process in processes:
                process.terminate()
            self._pool.shutdown(wait=False, cancel_futures=True)
            for process in processes:  # gone before this process goes on (or exits)
                process.join(timeout=5)
                if process.exitcode is None:
                    process.kill()
                interrupts.forget_child(process)
            self._pool = None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


def _came_back(future: Any, done: Done) -> bool:
    """Whether a future of a broken pool holds an outcome (then handed to `done`)."""
    from concurrent.futures import wait

    wait([future])
    if future.exception() is not None:
        return False
    done(future.result())
    return True


class RayEpisodeWorker:
    """The Ray actor: one EpisodeWorker, alive as long as the evaluation (or `runner`, a
    function run on each job instead)."""

    def __init__(self, runner: Callable[[EpisodeJob], EpisodeOutcome] | None = None):
        import socket

        import ray

        # which node of the cluster it runs on, in its label (warmups.jsonl's `worker`)
        self.node = ray.get_runtime_context().get_node_id()
        label = f"{socket.gethostname()}:{os.getpid()} node {self.node[:12]}"
        self.runner = runner or EpisodeWorker(label=label).run_caught

    def run(self, job: EpisodeJob) -> EpisodeOutcome:
        return self.runner(job)


def _import_ray():
    # read when Ray is imported: its C++ core would otherwise abort this process on SIGTERM (a
    # stack dump and exit by SIGABRT) instead of letting the command stop
    os.environ.setdefault("RAY_DISABLE_FAILURE_SIGNAL_HANDLER", "1")
    try:
        import ray
    except ImportError:
        raise EnvironmentProblem(
            "executor 'ray' needs Ray, which is not installed: pip install 'foci[ray]' (scripts/install.sh installs it)"
        ) from None
    return ray


class RayExecutor(EpisodeExecutor):
    """Ray actors, one per worker, each with its own warm simulator. The cluster is the one
    RAY_ADDRESS names, else the recipe's `executor.address`, else a Ray instance started here
    with `workers` CPUs (default: this machine's cores)."""

    name = "ray"

    def __init__(
        self, workers: int = 0, address: str | None = None, runner: Callable[[EpisodeJob], EpisodeOutcome] | None = None
    ):
        self.ray = _import_ray()
        self.runner = runner
        self.address = os.environ.get("RAY_ADDRESS") or address or None
        self.requested = workers
        self._started_here = False
        self._actors: list[Any] = []

    def _connect(self) -> None:
        ray = self.ray
        if ray.is_initialized():
            return
        import logging

        options: dict[str, Any] = {"logging_level": logging.WARNING, "log_to_driver": False, "include_dashboard": False}
        # ray.init replaces the SIGTERM handler with a bare exit(15): the command's own handlers
        # (foci_core.running.interrupts) are put back, so a signal stops it as it stops any other, and
        # one that comes while ray.init runs is taken as theirs (below).
        handlers, running = interrupts.current_handlers(), interrupts.started_processes()
        try:
            if self.address:
                ray.init(address=self.address, **options)
            else:
                os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
                # Ray starts its workers at nice 15: beside any other busy process (another run, a
                # test) they then get a fraction of a core, and a simulator's warm-up took 10x as
                # long as in a local pool's worker. The episodes are this instance's whole work.
                os.environ.setdefault("RAY_worker_niceness", "0")
                ray.init(
                    num_cpus=self.requested or os.cpu_count() or 1, object_store_memory=200 * 1024 * 1024, **options
                )
                self._started_here = True
        except (ConnectionError, RuntimeError, ValueError) as exc:
            where = f"the Ray cluster at {self.address}" if self.address else "a local Ray instance"
            raise EnvironmentProblem(f"cannot start or reach {where}: {str(exc).splitlines()[0]}") from None
        except SystemExit as exc:
            if exc.code != signal.SIGTERM:
                raise
            # Ray's handler, in place while ray.init ran, got a SIGTERM: what it started goes too
            ray.shutdown()
            interrupts.kill_started(but=running)  # what a half-made instance's shutdown leaves
            raise interrupts.signalled(signal.SIGTERM) from None
        finally:
            interrupts.restore_handlers(handlers)

    @property
    def workers(self) -> int:
        if self.requested:
            return self.requested
        self._connect()
        return max(1, int(self.ray.cluster_resources().get("CPU", 1)))

    def describe(self) -> str:
        where = self.address or "a local Ray instance"
        return f"ray ({self.workers} actors on {where})"

    def run(self, jobs: list[EpisodeJob], done: Done) -> None:
        if not jobs:
            return
        ray = self.ray
        self._connect()
        if not self._actors:
            actor = ray.remote(num_cpus=1)(RayEpisodeWorker)
            self._actors = [actor.remote(self.runner) for _ in range(self.workers)]
        # Checkpoints travel through Ray's object store: workers may be on machines without
        # this one's files. One packed copy per folder.
        packed: dict[str, Any] = {}

        def shipped(job: EpisodeJob) -> EpisodeJob:
            path = str(job.checkpoint)
            if path not in packed:
                packed[path] = PackedFolder.of(Path(path))
            return EpisodeJob(**{**job.__dict__, "checkpoint": packed[path]})

        queue = list(jobs)
        deaths = WorkerDeaths(self.notice)
        inflight: dict[Any, tuple[Any, EpisodeJob]] = {}
        for actor in self._actors:
            if queue:
                job = queue.pop(0)
                inflight[actor.run.remote(shipped(job))] = (actor, job)
        while inflight:
            ready, _ = ray.wait(list(inflight), num_returns=1)
            for ref in ready:
                actor, job = inflight.pop(ref)
                try:
                    outcome = ray.get(ref)
                except self.ray.exceptions.RayActorError as exc:
                    # one actor, one episode: the one that was running is rerun first, on a new actor
                    deaths.record(job, str(exc).splitlines()[0])
                    queue.insert(0, job)
                    self._actors.remove(actor)
                    actor = ray.remote(num_cpus=1)(RayEpisodeWorker).remote(self.runner)
                    self._actors.append(actor)
                    outcome = None
                if queue:
                    follow = queue.pop(0)
                    inflight[actor.run.remote(shipped(follow))] = (actor, follow)
                if outcome is not None:
                    done(outcome)

    def close(self) -> None:
        for actor in self._actors:
            self.ray.kill(actor)
        self._actors = []
        if self._started_here:
            self.ray.shutdown()
            self._started_here = False


def make_executor(
    kind: str,
    workers: int = 0,
    address: str | None = None,
    registry=None,
    adopted: dict[str, Any] | None = None,
    notice: Callable[[str], None] | None = None,
) -> EpisodeExecutor:
    executor: EpisodeExecutor
    if kind == "auto":  # resolved by the caller, who knows how many episodes there are
        raise FociError("executor 'auto' must be resolved with auto_executor(episodes) first")
    if kind == "serial":
        executor = SerialExecutor(registry, adopted)
    elif kind == "local":
        executor = LocalExecutor(workers)
    elif kind == "ray":
        executor = RayExecutor(workers, address)
    else:
        raise FociError(f"unknown executor '{kind}'; accepted: {', '.join(EXECUTORS)}")
    if notice is not None:
        executor.notice = notice
    return executor
