"""One evaluation episode as plain data (`EpisodeJob`, `EpisodeOutcome`), and the
`EpisodeWorker` every executor runs them on.

An `EpisodeWorker` builds a recipe's parts once and keeps them, simulator included, for every
episode it is given, so the simulator's warm-up (tens of seconds with a software Vulkan driver)
is paid once per worker and reported apart from the episodes. Before each episode it calls
`Parts.begin_episode(seed)`, so what an episode does depends on its seed alone.
"""

from __future__ import annotations

import contextlib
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
from typing import Any

from foci_core import errors
from foci_core.errors import FociError
from foci_core.parts.privileged import counting_reads
from foci_core.plugins.registry import get_registry
from foci_core.recipes.recipe import build_recipe
from foci_core.results.report import episode_plot, write_video
from foci_core.running import stopwatch
from foci_core.running.built_parts import Parts


@dataclass(frozen=True)
class PackedFolder:
    """A checkpoint folder as bytes, for workers that may not see this machine's files."""

    digest: str
    data: bytes

    @classmethod
    def of(cls, folder: Path) -> PackedFolder:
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
        return self.registry or get_registry()

    def _parts_for(self, job: EpisodeJob):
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
            _freeze_heap()
            outcome.warmup = {
                "worker": self.label,
                "task": job.task,
                "seconds": round(time.perf_counter() - started, 3),
            }
            self._warm.add((id(sim), job.task))
        # FOCI_PROFILE: the episode timed part by part (foci_core.running.stopwatch), into its row
        with stopwatch.recording() if stopwatch.wanted() else _not_timed() as timing:
            if timing is not None:
                sim = stopwatch.TimedSimulator(sim)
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
            # what the episode knew of the simulator's true state, and why (foci_core.parts.privileged)
            outcome.row = {
                "run": job.run,
                "episode": job.episode,
                **result.to_dict(),
                "privileged_reads": dict(sorted(reads.items())),
            }
            notes = truth.episode_notes()  # what the simulator did to the episode (a disturbance)
            if notes:
                outcome.row["simulator"] = notes
            if job.plot:
                outcome.plot_png = _episode_png(parts.true_simulator(), task, job, result)
        if timing is not None:
            outcome.row["profile"] = stopwatch.summary(timing)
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


def _freeze_heap() -> None:
    """What the warm-up built (models, caches, the simulator's scene) stays for the worker's life:
    collected once and frozen (`gc.freeze`), a garbage collection during an episode (the
    simulator's own at a scene rebuild, or Python's) scans only what that episode made."""
    import gc

    gc.unfreeze()
    gc.collect()
    gc.freeze()


@contextlib.contextmanager
def _not_timed():
    yield None


def _episode_png(sim: Any, task, job: EpisodeJob, result) -> bytes | None:
    record = sim.current_demo(task, job.seed)
    if record is None:
        return None
    first = record.observations[min(record.observations)]
    verdict = "success" if result.success else f"failure: {result.failure.value if result.failure else '?'}"
    with tempfile.TemporaryDirectory() as folder:  # rendered here, written by the driver
        path = Path(folder) / "episode.png"
        episode_plot(
            path,
            first.clouds,
            record.tcp_poses.translation,
            result.info.get("predicted_tcp", []),
            f"{task.name} seed {job.seed} ({verdict})",
        )
        return path.read_bytes()


def _episode_video(sim: Any) -> dict[str, bytes]:
    """The filmed episode as MP4 and GIF bytes (encoded here, written by the driver)."""

    frames, fps = sim.video()
    with tempfile.TemporaryDirectory() as folder:
        return {path.suffix: path.read_bytes() for path in write_video(Path(folder) / "episode", frames, fps)}


def raise_outcome_error(outcome: EpisodeOutcome) -> None:
    assert outcome.error is not None, "raise_outcome_error needs an outcome that failed"
    kind, message = outcome.error
    cls = getattr(errors, kind, None)
    if isinstance(cls, type) and issubclass(cls, FociError):
        raise cls(message)
    raise RuntimeError(f"episode {outcome.job.task} seed {outcome.job.seed} failed {message}")


def recipe_key(recipe: Any) -> str:
    """The key under which a worker keeps a recipe's parts (for `adopted`)."""
    return _recipe_key(recipe.resolved())
