"""Where evaluation episodes run: `serial` (this process), `local` (a process pool over this
machine's cores) or `ray` (Ray actors on a cluster, or on a local Ray instance).

Every executor runs the same `EpisodeWorker`: it builds a recipe's parts once and keeps them,
simulator included, for every episode it is given, so the simulator's warm-up (tens of seconds
with a software Vulkan driver) is paid once per worker and reported apart from the episodes.
Before each episode it calls `Parts.begin_episode(seed)`, so what an episode does depends on its
seed alone; a parallel evaluation then gives, episode by episode, the rows a serial one gives.
Workers send rows (and episode plots) back to the process that started the evaluation, which
alone writes the run folder: Ray workers on other machines need no shared file system.
"""

from __future__ import annotations

import abc
import io
import json
import os
import socket
import tarfile
import tempfile
import time
import traceback
from dataclasses import dataclass
from hashlib import sha256
from pathlib import Path
from typing import Any, Callable

from . import errors
from .errors import EnvironmentProblem, FociError
from .privileged import counting_reads

EXECUTORS = ("serial", "local", "ray")


@dataclass(frozen=True)
class PackedFolder:
    """A checkpoint folder as bytes, for workers that may not see this machine's files."""

    digest: str
    data: bytes

    @classmethod
    def of(cls, folder: Path) -> "PackedFolder":
        buffer = io.BytesIO()
        with tarfile.open(fileobj=buffer, mode="w:gz") as tar:
            tar.add(str(folder), arcname=".")
        data = buffer.getvalue()
        return cls(sha256(data).hexdigest()[:16], data)

    def unpack(self) -> Path:
        """The folder, unpacked once per machine under the temporary directory."""
        out = Path(tempfile.gettempdir()) / "foci-checkpoints" / self.digest
        if not (out / ".complete").is_file():
            out.mkdir(parents=True, exist_ok=True)
            with tarfile.open(fileobj=io.BytesIO(self.data), mode="r:gz") as tar:
                try:
                    tar.extractall(out, filter="data")
                except TypeError:  # a Python without extraction filters (before 3.10.12 / 3.11.4)
                    tar.extractall(out)
            (out / ".complete").write_text("")
        return out


@dataclass(frozen=True)
class EpisodeJob:
    """One episode for a worker: everything it needs travels with it (plain data)."""

    folder: int  # which of the evaluated run folders it belongs to
    recipe: dict[str, Any]  # the resolved recipe
    source: str
    task: str
    run: int
    episode: int
    seed: int
    checkpoint: str | PackedFolder
    plot: bool = False
    film: bool = False  # evaluation.video_episodes: the simulator's render camera films it


@dataclass
class EpisodeOutcome:
    job: EpisodeJob
    row: dict[str, Any] | None = None
    warmup: dict[str, Any] | None = None  # set when this worker first warmed its simulator for the task
    plot_png: bytes | None = None
    video: dict[str, bytes] | None = None  # {".mp4": ..., ".gif": ...} of a filmed episode
    error: tuple[str, str] | None = None  # (FociError subclass name or "bug", message or traceback)


def _recipe_key(recipe: dict[str, Any]) -> str:
    return json.dumps(recipe, sort_keys=True, default=str)


class EpisodeWorker:
    """Runs episodes, keeping each recipe's parts (and one simulator per simulator setting,
    shared between recipes) from one episode to the next."""

    def __init__(self, registry=None, adopted: dict[str, Any] | None = None, label: str = ""):
        self.registry = registry
        self.label = label or f"{socket.gethostname()}:{os.getpid()}"
        self._parts: dict[str, Any] = dict(adopted or {})  # recipe key -> Parts
        self._own: set[str] = set()  # keys of the Parts this worker built (and so closes)
        self._simulators: dict[str, Any] = {}  # simulator setting -> simulator
        self._loaded: dict[str, tuple[str, str]] = {}  # recipe key -> (task, checkpoint) its policy holds
        self._warm: set[tuple[int, str]] = set()  # (simulator id, task) already warmed

    def _registry(self):
        from .registry import get_registry

        return self.registry or get_registry()

    def _parts_for(self, job: EpisodeJob):
        from .pipeline import Parts
        from .recipe import build_recipe

        key = _recipe_key(job.recipe)
        if key not in self._parts:
            recipe = build_recipe(job.recipe, job.source, registry=self._registry())
            sim_key = _recipe_key(job.recipe.get("simulator", {}))
            shared = {"simulator": self._simulators[sim_key]} if sim_key in self._simulators else {}
            parts = Parts(recipe, self._registry(), shared=shared)
            self._simulators.setdefault(sim_key, parts.true_simulator())
            self._parts[key] = parts
            self._own.add(key)
        return key, self._parts[key]

    def run(self, job: EpisodeJob) -> EpisodeOutcome:
        key, parts = self._parts_for(job)
        task = self._registry().task(job.task).spec
        sim = parts.simulator  # the policy's view: privileged state behind the guard
        outcome = EpisodeOutcome(job)
        checkpoint = job.checkpoint.unpack() if isinstance(job.checkpoint, PackedFolder) else Path(job.checkpoint)
        if self._loaded.get(key) != (job.task, str(checkpoint)):
            parts.policy.load(checkpoint)
            self._loaded[key] = (job.task, str(checkpoint))
        if (id(sim), job.task) not in self._warm:
            # Warm-up, timed apart: the first reset builds the scene and compiles the camera's
            # shaders, and one unrecorded episode pays every other first-time cost (the planner's
            # robot model, the estimator's object models, torch's first call). An episode depends
            # on its seed alone, so the recorded one that follows is unchanged by it.
            started = time.perf_counter()
            parts.begin_episode(job.seed)
            parts.policy.run_episode(sim, task, job.seed)
            outcome.warmup = {"worker": self.label, "task": job.task,
                              "seconds": round(time.perf_counter() - started, 3)}
            self._warm.add((id(sim), job.task))
        parts.begin_episode(job.seed)
        truth = parts.true_simulator()  # films the episode; the policy never sees it
        truth.record_video(job.film)
        try:
            started = time.perf_counter()
            with counting_reads() as reads:
                result = parts.policy.run_episode(sim, task, job.seed)
            result.seconds = result.seconds or (time.perf_counter() - started)
            if job.film:
                outcome.video = _episode_video(truth)
        finally:
            truth.record_video(False)
        # what the episode knew of the simulator's true state, and why (foci_core.privileged)
        outcome.row = {"run": job.run, "episode": job.episode, **result.to_dict(),
                       "privileged_reads": dict(sorted(reads.items()))}
        if job.plot:
            outcome.plot_png = _episode_png(parts.true_simulator(), task, job, result)
        return outcome

    def run_caught(self, job: EpisodeJob) -> EpisodeOutcome:
        """`run`, with a failure sent back as data (for workers in other processes)."""
        try:
            return self.run(job)
        except FociError as exc:
            return EpisodeOutcome(job, error=(type(exc).__name__, str(exc)))
        except Exception:  # a bug: its traceback goes back whole
            return EpisodeOutcome(job, error=("bug", f"in worker {self.label}:\n{traceback.format_exc()}"))

    def close(self) -> None:
        for key in self._own:
            self._parts[key].close()  # closes the simulator too; a shared one closes once
        self._parts.clear()
        self._own.clear()
        self._simulators.clear()


def _episode_png(sim: Any, task, job: EpisodeJob, result) -> bytes | None:
    from .report import episode_plot

    record = sim.current_demo(task, job.seed)
    if record is None:
        return None
    first = record.observations[min(record.observations)]
    verdict = "success" if result.success else f"failure: {result.failure.value if result.failure else '?'}"
    with tempfile.TemporaryDirectory() as folder:  # rendered here, written by the driver
        path = Path(folder) / "episode.png"
        episode_plot(path, first.clouds, record.tcp_poses.translation, result.info.get("predicted_tcp", []),
                     f"{task.name} seed {job.seed} ({verdict})")
        return path.read_bytes()


def _episode_video(sim: Any) -> dict[str, bytes]:
    """The filmed episode as MP4 and GIF bytes (encoded here, written by the driver)."""
    from .report import write_video

    frames, fps = sim.video()
    with tempfile.TemporaryDirectory() as folder:
        return {path.suffix: path.read_bytes() for path in write_video(Path(folder) / "episode", frames, fps)}


def raise_outcome_error(outcome: EpisodeOutcome) -> None:
    kind, message = outcome.error
    cls = getattr(errors, kind, None)
    if isinstance(cls, type) and issubclass(cls, FociError):
        raise cls(message)
    raise RuntimeError(f"episode {outcome.job.task} seed {outcome.job.seed} failed {message}")


# ---------------------------------------------------------------------------- executors

Done = Callable[[EpisodeOutcome], None]


class Executor(abc.ABC):
    name = ""

    @abc.abstractmethod
    def run(self, jobs: list[EpisodeJob], done: Done) -> None:
        """Run every job; call `done` in this process with each outcome as it arrives."""

    def describe(self) -> str:
        return self.name

    def close(self) -> None:
        """Stop the workers."""


class SerialExecutor(Executor):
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


def _pool_init() -> None:
    import signal

    for name, value in _ONE_THREAD.items():  # before numpy or torch is imported in this process
        os.environ.setdefault(name, value)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle


def _pool_run(job: EpisodeJob) -> EpisodeOutcome:
    global _POOL_WORKER
    if _POOL_WORKER is None:
        _POOL_WORKER = EpisodeWorker()
    return _POOL_WORKER.run_caught(job)


class LocalExecutor(Executor):
    """A pool of worker processes on this machine, one per core unless told otherwise."""

    name = "local"

    def __init__(self, workers: int = 0):
        self.workers = workers or os.cpu_count() or 1
        self._pool = None

    def describe(self) -> str:
        return f"local ({self.workers} worker processes)"

    def run(self, jobs: list[EpisodeJob], done: Done) -> None:
        import multiprocessing
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

        if not jobs:
            return
        if self._pool is None:
            # spawned, not forked: a fork would copy this process's SAPIEN and torch state
            self._pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"),
                                             initializer=_pool_init)
        pending = {self._pool.submit(_pool_run, job) for job in jobs}
        try:
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in finished:
                    done(future.result())
        except BaseException:
            self._terminate()
            raise

    def _terminate(self) -> None:
        if self._pool is not None:
            for process in list(getattr(self._pool, "_processes", {}).values()):
                process.terminate()
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


class RayEpisodeWorker:
    """The Ray actor: one EpisodeWorker, alive as long as the evaluation."""

    def __init__(self):
        self.worker = EpisodeWorker()

    def run(self, job: EpisodeJob) -> EpisodeOutcome:
        return self.worker.run_caught(job)


def _import_ray():
    try:
        import ray
    except ImportError:
        raise EnvironmentProblem("executor 'ray' needs Ray, which is not installed: pip install 'foci[ray]' "
                                 "(scripts/install.sh installs it)") from None
    return ray


class RayExecutor(Executor):
    """Ray actors, one per worker, each with its own warm simulator. The cluster is the one
    RAY_ADDRESS names, else the recipe's `executor.address`, else a Ray instance started here
    with `workers` CPUs (default: this machine's cores)."""

    name = "ray"

    def __init__(self, workers: int = 0, address: str | None = None):
        self.ray = _import_ray()
        self.address = os.environ.get("RAY_ADDRESS") or address or None
        self.requested = workers
        self._started_here = False
        self._actors: list[Any] = []

    def _connect(self) -> None:
        ray = self.ray
        if ray.is_initialized():
            return
        import logging

        options: dict[str, Any] = {"logging_level": logging.WARNING, "log_to_driver": False,
                                   "include_dashboard": False}
        try:
            if self.address:
                ray.init(address=self.address, **options)
            else:
                os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
                # Ray starts its workers at nice 15: beside any other busy process (another run, a
                # test) they then get a fraction of a core, and a simulator's warm-up took 10x as
                # long as in a local pool's worker. The episodes are this instance's whole work.
                os.environ.setdefault("RAY_worker_niceness", "0")
                ray.init(num_cpus=self.requested or os.cpu_count() or 1,
                         object_store_memory=200 * 1024 * 1024, **options)
                self._started_here = True
        except (ConnectionError, RuntimeError, ValueError) as exc:
            where = f"the Ray cluster at {self.address}" if self.address else "a local Ray instance"
            raise EnvironmentProblem(f"cannot start or reach {where}: {str(exc).splitlines()[0]}") from None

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
            self._actors = [actor.remote() for _ in range(self.workers)]
        # Checkpoints travel through Ray's object store: workers may be on machines without
        # this one's files. One packed copy per folder.
        packed: dict[str, Any] = {}

        def shipped(job: EpisodeJob) -> EpisodeJob:
            path = str(job.checkpoint)
            if path not in packed:
                packed[path] = PackedFolder.of(Path(path))
            return EpisodeJob(**{**job.__dict__, "checkpoint": packed[path]})

        queue = list(jobs)
        inflight: dict[Any, Any] = {}
        for actor in self._actors:
            if queue:
                inflight[actor.run.remote(shipped(queue.pop(0)))] = actor
        while inflight:
            ready, _ = ray.wait(list(inflight), num_returns=1)
            for ref in ready:
                actor = inflight.pop(ref)
                if queue:
                    inflight[actor.run.remote(shipped(queue.pop(0)))] = actor
                try:
                    outcome = ray.get(ref)
                except self.ray.exceptions.RayActorError as exc:
                    raise EnvironmentProblem(f"a Ray worker died: {str(exc).splitlines()[0]}") from None
                done(outcome)

    def close(self) -> None:
        for actor in self._actors:
            self.ray.kill(actor)
        self._actors = []
        if self._started_here:
            self.ray.shutdown()
            self._started_here = False


def make_executor(kind: str, workers: int = 0, address: str | None = None, registry=None,
                  adopted: dict[str, Any] | None = None) -> Executor:
    if kind == "serial":
        return SerialExecutor(registry, adopted)
    if kind == "local":
        return LocalExecutor(workers)
    if kind == "ray":
        return RayExecutor(workers, address)
    raise FociError(f"unknown executor '{kind}'; accepted: {', '.join(EXECUTORS)}")



def recipe_key(recipe: Any) -> str:
    """The key under which a worker keeps a recipe's parts (for `adopted`)."""
    return _recipe_key(recipe.resolved())
