"""Collecting expert demonstrations: shared by `foci demos collect` and the pipeline's demos stage.

Collection is resumable. While it runs, each finished demo is written at once, whole, into a
folder beside the final file (`<file>.partial/`, one small demo file per kept seed, and
`progress.json` recording every seed tried); an interruption loses at most the demo being
simulated, and the same command resumes with the next seed. When enough demos are kept they
are merged into the final file (written under a temporary name, then renamed) and the folder
is removed.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from foci_core.data.demofile import read_demos, write_demos
from foci_core.errors import DataFileError, FociError
from foci_core.files import read_json_record, write_json_atomic
from foci_core.parts.interfaces import Simulator
from foci_core.running import interrupts
from foci_core.running.runfolder import LOCK_FILE, lock_run_folder, release_run_folder, released_after
from foci_core.types import Demo, TaskSpec

PROGRESS = "progress.json"
PROGRESS_FORMAT = "foci-collection"


@dataclass
class Collection:
    kept: int = 0  # demos kept so far
    tried: int = 0  # seeds tried so far (resumed ones included)
    failed_seeds: list[int] = field(default_factory=list)
    resumed: int = 0  # seeds already tried by the interrupted collection this one continued
    demos: list[Demo] = field(default_factory=list)  # the kept demos, once the file is written
    unseen: dict[int, list[str]] = field(default_factory=dict)  # seed -> task objects its first view misses


MIN_VISIBLE_POINTS = 10  # fewer points of an object in a demo's first view: the demo cannot teach


def unseen_objects(demo: Demo, task: TaskSpec) -> list[str]:
    """The task objects the demo's first observation does not show: a policy trained on it
    would have no cloud (or pose) of them."""
    if not demo.observations:
        return list(task.objects)
    first = demo.observations[min(demo.observations)]
    # judged where the simulator reports a cloud (possibly empty) for the object
    return [n for n in task.objects if n in first.clouds and len(first.clouds[n]) < MIN_VISIBLE_POINTS]


def partial_folder(path: Path) -> Path:
    """Where an unfinished collection into `path` keeps its demos."""
    path = Path(path)
    return path.with_name(path.name + ".partial")


class _Progress:
    """The record of an unfinished collection: who it is for, and every seed tried so far."""

    def __init__(self, folder: Path, identity: dict[str, Any]):
        self.folder, self.identity = folder, identity
        self.attempts: list[dict[str, Any]] = []  # {"seed", "success", "file" (kept) or None}

    @classmethod
    def open(cls, folder: Path, identity: dict[str, Any], target: Path) -> _Progress:
        progress = cls(folder, identity)
        record_path = folder / PROGRESS
        if not record_path.is_file():
            return progress
        record = read_json_record(
            record_path, "pass --fresh to discard it", damage="unreadable record of an interrupted collection"
        )
        problem = _progress_problem(record)
        if problem:
            raise DataFileError(
                f"{record_path}: {problem}, in the record of an interrupted collection; pass --fresh to discard it"
            )
        stored = record["identity"]
        attempts = [dict(a) for a in record["attempts"]]
        if stored != identity:
            changed = sorted(k for k in set(stored) | set(identity) if stored.get(k) != identity.get(k))
            then = ", ".join(f"{k}={stored.get(k)!r} (now {identity.get(k)!r})" for k in changed)
            raise FociError(
                f"{folder} holds an interrupted collection into {target} started with {then}; "
                "run that command again to resume it, or pass --fresh to discard it"
            )
        for attempt in attempts:  # a kept demo whose file is gone (or half-copied) is tried again
            name = attempt.get("file")
            if name is None or _readable(folder / name):
                progress.attempts.append(attempt)
        return progress

    def save(self) -> None:
        write_json_atomic(
            self.folder / PROGRESS, {"format": PROGRESS_FORMAT, "identity": self.identity, "attempts": self.attempts}
        )

    @property
    def tried_seeds(self) -> set[int]:
        return {int(a["seed"]) for a in self.attempts}

    def kept_files(self) -> list[Path]:
        return [self.folder / a["file"] for a in sorted(self.attempts, key=lambda a: a["seed"]) if a.get("file")]


def _progress_problem(record: Any) -> str | None:
    """What is wrong with a progress.json, in a phrase (None: nothing)."""
    if not isinstance(record, dict):
        return f"a JSON {type(record).__name__}, expected an object"
    if not isinstance(record.get("identity"), dict):
        return "'identity' is missing or not an object"
    if not isinstance(record.get("attempts"), list):
        return "'attempts' is missing or not a list"
    for i, attempt in enumerate(record["attempts"]):
        if not isinstance(attempt, dict):
            return f"attempts[{i}] is not an object"
        seed, name = attempt.get("seed"), attempt.get("file")
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            return f"attempts[{i}].seed is {seed!r}, expected a seed (0 or more)"
        if not isinstance(attempt.get("success"), bool):
            return f"attempts[{i}].success is {attempt.get('success')!r}, expected true or false"
        if name is not None and (not isinstance(name, str) or Path(name).name != name or not name.endswith(".h5")):
            return f"attempts[{i}].file is {name!r}, expected null or a demo file name in the folder"
    return None


def _readable(path: Path) -> bool:
    try:
        return len(read_demos(path)) == 1
    except FociError:
        return False


def collect_to_file(
    simulator: Simulator,
    task: TaskSpec,
    path: Path,
    count: int,
    seed: int,
    max_attempts: int,
    keep_failures: bool = False,
    on_attempt: Callable[[Collection, int], None] | None = None,
    settings: dict[str, Any] | None = None,
    fresh: bool = False,
    require_all: bool = False,
) -> Collection:
    """Run the task's expert from seeds seed, seed+1, ... until `count` demos are kept or
    `max_attempts` seeds were tried (failed demos are kept only with `keep_failures`), into
    the demo file `path`, resuming an interrupted collection into it (same
    task, first seed, keep_failures and `settings`, e.g. the simulator's config) unless `fresh`.

    With `require_all`, too few successes raise FociError and the partial folder stays (a
    later run with more attempts continues from the next seed); otherwise the demos kept are
    written and the caller decides."""

    path = Path(path)
    folder = partial_folder(path)
    with released_after(folder):
        existed = folder.exists()
        lock_run_folder(folder)  # one collection into a file at a time (the second says who has it)
        if fresh and existed:
            for entry in folder.iterdir():
                if entry.name != LOCK_FILE:
                    shutil.rmtree(entry) if entry.is_dir() else entry.unlink()
        return _collect(
            simulator, task, path, folder, count, seed, max_attempts, keep_failures, on_attempt, settings, require_all
        )


def _collect(
    simulator: Simulator,
    task: TaskSpec,
    path: Path,
    folder: Path,
    count: int,
    seed: int,
    max_attempts: int,
    keep_failures: bool,
    on_attempt: Callable[[Collection, int], None] | None,
    settings: dict[str, Any] | None,
    require_all: bool,
) -> Collection:
    identity = {"task": task.name, "seed": int(seed), "keep_failures": bool(keep_failures), "settings": settings or {}}
    progress = _Progress.open(folder, identity, path)
    out = Collection(
        kept=len(progress.kept_files()),
        tried=len(progress.attempts),
        resumed=len(progress.attempts),
        failed_seeds=sorted(int(a["seed"]) for a in progress.attempts if not a["success"]),
    )
    if out.resumed and on_attempt is not None:  # show where the interrupted collection got to
        on_attempt(out, max(progress.tried_seeds))
    current = seed
    while out.kept < count and out.tried < max_attempts:
        while current in progress.tried_seeds:
            current += 1
        demo = simulator.expert_demo(task, current)
        demo.meta[FRAMES_KEY] = dict(task.frames)  # its poses and meshes are in these (see stale_frames)
        missed = unseen_objects(demo, task)
        if missed:  # reported now, not when training finds no sample of them
            out.unseen[current] = missed
        name = None
        if (demo.success and not missed) or keep_failures:
            name = f"seed-{current:010d}.h5"
            save_collection(folder / name, task, [demo])  # whole, or not at all
            out.kept += 1
        progress.attempts.append({"seed": current, "success": bool(demo.success and not missed), "file": name})
        progress.save()
        # a Ctrl-C that a destructor swallowed (SAPIEN's Scene.__del__) stops here, the demo kept
        interrupts.raise_if_interrupted()
        out.tried += 1
        if not demo.success or missed:
            out.failed_seeds.append(current)
        if on_attempt is not None:
            on_attempt(out, current)
        current += 1
    if require_all and out.kept < count:
        unseen = ""
        if out.unseen:
            first = min(out.unseen)
            unseen = (
                f"; on {len(out.unseen)} of them the camera does not see "
                f"{', '.join(repr(n) for n in out.unseen[first])} (seed {first}): place the camera "
                f"where it sees every task object"
            )
        raise FociError(
            f"the expert of task '{task.name}' succeeded on only {out.kept} of {out.tried} seeds "
            f"(from seed {seed}){unseen}; raise the attempts to try more seeds: the collection "
            f"resumes from {folder}"
        )
    out.demos = [d for f in progress.kept_files() for d in read_demos(f)]
    save_collection(path, task, out.demos)
    release_run_folder(folder)
    shutil.rmtree(folder, ignore_errors=True)
    return out


def file_info(task: TaskSpec, demos: list[Demo]) -> tuple[dict[str, Any], dict[str, str]]:
    """(env_info, versions) for `write_demos`, from what the simulator put into the demos' meta:
    the env they ran in, what it was made with (`make_kwargs`), and the per-episode `env_kwargs`
    where every demo shares them (each demo keeps its own)."""
    meta = demos[0].meta if demos else {}
    versions = {str(k): str(v) for k, v in (meta.get("versions") or {}).items()}  # the simulator's libraries
    kwargs = [d.meta.get("env_kwargs", {}) for d in demos]
    shared = {k: v for k, v in (kwargs[0] if kwargs else {}).items() if all(kw.get(k) == v for kw in kwargs)}
    env_info = {
        "env_id": meta.get("env_id", task.env_id),
        "task": task.name,
        "robot": task.robot,
        "control_mode": meta.get("control_mode", ""),
        "max_episode_steps": meta.get("max_episode_steps", 0),
        "env_kwargs": {**meta.get("make_kwargs", {}), **shared},
    }
    return env_info, versions


FRAMES_KEY = "object_frames"


def stale_frames(demos: list[Demo], task: TaskSpec) -> str | None:
    """Why demos of `task` no longer fit it, or None. A demo's object poses and meshes are
    expressed in the functional frames its task had when it was recorded (`TaskSpec.frames`);
    a task whose frames changed since needs its demos recorded again. A demo from before the
    frames were recorded counts as recorded without any, so it is stale for a task that has some."""
    want = dict(task.frames)
    for demo in demos:
        had = dict(demo.meta.get(FRAMES_KEY, {}))
        if had != want:
            return (
                f"seed {demo.seed} was recorded with the object frames {had or 'none'}, "
                f"and task '{task.name}' now has {want or 'none'}"
            )
    return None


def save_collection(path: Path, task: TaskSpec, demos: list[Demo]) -> int:
    env_info, versions = file_info(task, demos)
    return write_demos(path, demos, env_info=env_info, versions=versions)
