"""Run folders: every run writes its resolved recipe and the versions of what it used.

runs/<recipe-name>/
  recipe.yaml        the resolved recipe (every default filled in)
  versions.json      Foci, Python, key libraries, and each part's plugin distribution/version
  ...                stage outputs (demos/, segments/, checkpoints/, results.jsonl, report.md)
"""

from __future__ import annotations

import atexit
import contextlib
import json
import os
import platform
import shutil
import socket
import sys
import tempfile
import time
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from foci_core import __version__
from foci_core.errors import FociError, RecipeError
from foci_core.files import check_output_folder, write_json_atomic, write_text_atomic
from foci_core.plugins.doctor import CORE_LIBRARIES, versions_of
from foci_core.plugins.registry import get_registry
from foci_core.recipes.recipe import Recipe
from foci_core.recipes.recipe_files import safe_load_bounded
from foci_core.running.episode_rows import RESULTS_FILE, SEEDS_FILE


def library_versions() -> dict[str, str | None]:
    """Versions of core's libraries and of those each plugin says its parts use."""

    out = versions_of(CORE_LIBRARIES)
    for _, answer in get_registry().call_each("foci_run_versions"):
        if isinstance(answer, dict):  # anything else is ignored: a record must not stop a run
            out.update({str(k): (None if v is None else str(v)) for k, v in answer.items()})
    return out


def versions_record(recipe: Recipe) -> dict[str, Any]:
    """What made a run: Foci, Python, the libraries (core's, and those each plugin names through
    `foci_run_versions`) and each part's plugin distribution and version."""

    return {
        "foci": __version__,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "executable": sys.executable,
        "libraries": library_versions(),
        "plugins": recipe.plugin_versions(),
        "tasks": task_versions(recipe),
        "written": datetime.now(UTC).isoformat(timespec="seconds"),
    }


def task_versions(recipe: Recipe) -> dict[str, dict[str, str]]:
    """Each of the recipe's tasks -> the distribution (and its version) that registered it, as
    `plugin_versions` records each part's: a task is a part a plugin provides too."""

    tasks = get_registry().tasks
    return {
        name: {"distribution": tasks[name].distribution, "version": tasks[name].version}
        for name in recipe.model.tasks
        if name in tasks
    }


def default_run_dir(recipe: Recipe, root: Path = Path("runs")) -> Path:
    return root / recipe.name


# Recipe keys a run may change and still resume: more episodes or runs extend the results
# (along the same seed list, foci_core.running.episode_rows); the executor changes where episodes run, not
# what they give.
RESUMABLE_KEYS = ("evaluation.episodes", "evaluation.runs", "evaluation.plot_episodes", "evaluation.video_episodes")
RESUMABLE_SECTIONS = ("executor",)
# What a run folder holds that a resume would reuse.
STAGE_OUTPUTS = ("results.jsonl", "checkpoints", "demos", "segments")


def _holds_output(path: Path) -> bool:
    """An empty file or folder (an evaluation that failed before its first episode) holds nothing."""
    if path.is_dir():
        return any(path.iterdir())
    return path.is_file() and path.stat().st_size > 0


def recipe_differences(old: Any, new: Any, prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two resolved recipes (as plain data)."""
    if isinstance(old, dict) and isinstance(new, dict):
        out: list[str] = []
        for key in sorted(set(old) | set(new), key=str):
            out += recipe_differences(old.get(key), new.get(key), f"{prefix}{key}.")
        return out
    return [] if old == new else [prefix.rstrip(".")]


def check_resumable(recipe: Recipe, out: Path) -> None:
    """Refuse to resume in `out` when what it holds came from another recipe: its results would
    be reused as if they were this recipe's (an evaluation under other perturbations, say)."""
    import yaml

    stored = out / "recipe.yaml"
    if not stored.is_file() or not any(_holds_output(out / name) for name in STAGE_OUTPUTS):
        return
    try:
        old = safe_load_bounded(stored.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError, RecipeError):
        old = None
    if not isinstance(old, dict):  # damaged: nothing tells which recipe made what the folder holds
        raise RecipeError(
            f"{stored} is damaged (not a recipe written by Foci), so {out}'s results cannot be told "
            "apart from another recipe's: pass --fresh to discard them, or --out for another folder"
        )
    changed = [
        k
        for k in recipe_differences(old, yaml.safe_load(recipe.to_yaml()))
        if k not in RESUMABLE_KEYS and k.split(".")[0] not in RESUMABLE_SECTIONS
    ]
    if changed:
        more = f" (and {len(changed) - 1} more)" if len(changed) > 1 else ""
        raise RecipeError(
            f"{out} holds results of another recipe: '{changed[0]}' differs{more}; "
            f"pass --fresh to discard them, or --out for another folder"
        )


# ---------------------------------------------------------------------------- one writer

LOCK_FILE = ".foci-lock"
_HELD: dict[Path, tuple[int, Path]] = {}  # resolved folder -> (descriptor, lock file) held here


class RunFolderBusy(FociError):
    """Another process is writing the run folder."""


def _holder(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return data if isinstance(data, dict) else {}
    except (OSError, ValueError):
        return {}


def _alive(pid: Any) -> bool:
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _busy(out: Path, holder: dict[str, Any]) -> RunFolderBusy:
    who = f"pid {holder.get('pid', '?')} on {holder.get('host', '?')}"
    command = f" ({holder['command']}, since {holder.get('since', '?')})" if holder.get("command") else ""
    return RunFolderBusy(
        f"{out} is in use by {who}{command}: wait for it to end, or give another --out "
        f"(if that process is gone, remove {out / LOCK_FILE})"
    )


# Which lock a run folder gets: the kernel's (flock, the default) or, where flock is missing or
# does not lock across the machines sharing the folder (file systems mounted with a node-local
# flock), a lock file created exclusively and holding its holder's pid: FOCI_RUN_LOCK=file.
LOCK_SETTING = "FOCI_RUN_LOCK"
LOCK_KINDS = ("flock", "file")
# A lock file still empty after this long was left by a holder that died while creating it.
_EMPTY_LOCK_SECONDS = 10.0


def _lock_kind(out: Path) -> str:
    kind = os.environ.get(LOCK_SETTING, "").strip().lower() or "flock"
    if kind not in LOCK_KINDS:
        raise FociError(f"{LOCK_SETTING}={kind!r}: expected one of {', '.join(LOCK_KINDS)}")
    if kind == "flock" and not _flock_works(out):
        return "file"
    return kind


def _flock_works(folder: Path) -> bool:
    """Whether the file system of `folder` gives flock (some network file systems refuse it)."""
    import fcntl

    fd, probe = tempfile.mkstemp(prefix=".foci-probe-", dir=folder)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return True
    except OSError:
        return False
    finally:
        os.close(fd)
        os.unlink(probe)


def _by_flock(out: Path, path: Path) -> int:
    """The kernel's lock: a holder that died leaves nothing to clean up."""
    import fcntl

    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except IsADirectoryError:
            raise FociError(f"{path} is a folder, where the run folder's lock file goes: remove it") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise _busy(out, _holder(path)) from None
        try:  # the file may have been removed (and made again) by its last holder meanwhile
            if os.fstat(fd).st_ino == os.stat(path).st_ino:
                return fd
        except FileNotFoundError:
            pass
        os.close(fd)


def _stale(path: Path) -> bool:
    """Whether the lock file at `path` was left by a holder that is gone: a dead pid on this
    host, or nothing written long after it was made. A holder on another host is never judged
    from here."""
    holder = _holder(path)
    if not holder:
        try:
            return path.stat().st_size == 0 and _age(path) > _EMPTY_LOCK_SECONDS
        except FileNotFoundError:
            return False
    return holder.get("host") == socket.gethostname() and not _alive(holder.get("pid"))


def _age(path: Path) -> float:
    return time.time() - path.stat().st_mtime


def _by_file(out: Path, path: Path) -> int:
    """A lock file created exclusively (O_EXCL, atomic on local and NFS file systems). A stale
    one is removed only under a breaker folder (mkdir is atomic too) and only if it is still
    stale once the breaker is held, so two takers never both remove a live lock."""
    import fcntl

    breaker = path.with_name(path.name + ".break")
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            if path.is_dir():
                raise FociError(f"{path} is a folder, where the run folder's lock file goes: remove it") from None
        else:
            with contextlib.suppress(OSError):  # where flock works too: flock holders see it
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return fd
        if not _stale(path):
            raise _busy(out, _holder(path))
        try:
            os.mkdir(breaker)
        except FileExistsError:
            if _age(breaker) > _EMPTY_LOCK_SECONDS:  # its maker died while breaking
                with contextlib.suppress(OSError):
                    os.rmdir(breaker)
                continue
            raise _busy(out, _holder(path)) from None
        try:
            if _stale(path):
                path.unlink(missing_ok=True)
        finally:
            os.rmdir(breaker)


def lock_run_folder(out: Path) -> bool:
    """Hold `out` for this process (until `release_run_folders` or its end), so that two
    commands never write one folder; another holder is refused in one line naming its pid and
    host. The lock is the kernel's (flock), so a holder that died leaves nothing to clean up;
    where the file system has none (or with FOCI_RUN_LOCK=file), a lock file made exclusively,
    of which a dead pid's on this host is taken over. Returns whether the folder was created
    for it."""
    key = Path(out).resolve()
    if key in _HELD:
        return False
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    path = out / LOCK_FILE
    fd = _by_file(out, path) if _lock_kind(out) == "file" else _by_flock(out, path)
    record = {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "command": " ".join(sys.argv[:3]),
        "since": datetime.now(UTC).isoformat(timespec="seconds"),
    }
    os.ftruncate(fd, 0)
    os.write(fd, (json.dumps(record) + "\n").encode())
    _HELD[key] = (fd, path)
    return created


def release_run_folder(out: Path) -> None:
    held = _HELD.pop(Path(out).resolve(), None)
    if held is not None:
        fd, path = held
        try:
            path.unlink(missing_ok=True)  # removed while held, so no one locks a file on its way out
        finally:
            os.close(fd)


@contextlib.contextmanager
def released_after(*folders: Path) -> Iterator[None]:
    """Let go, at the end, of those of `folders` this process did not hold at the start (what
    a stage locks through `prepare_run_dir` is free again once it is done)."""
    before = {f for f in folders if Path(f).resolve() in _HELD}
    try:
        yield
    finally:
        for folder in folders:
            if folder not in before:
                release_run_folder(folder)


def release_run_folders() -> None:
    """Let go of every run folder this process holds (the CLI does, when a command ends)."""
    for key in list(_HELD):
        release_run_folder(key)


atexit.register(release_run_folders)


def prepare_run_dir(recipe: Recipe, out: Path, fresh: bool = False) -> Path:
    """Create `out`, hold it for this process (`lock_run_folder`) and write recipe.yaml and
    versions.json into it (overwriting both), after checking that it resumes the same recipe
    (unless `fresh`: earlier results are discarded). A refused folder is left as it was."""
    check_output_folder(out)
    before = os.stat(out) if out.is_dir() else None
    created = lock_run_folder(out)
    if not fresh:
        try:
            check_resumable(recipe, out)
        except FociError:
            release_run_folder(out)
            if created:
                shutil.rmtree(out, ignore_errors=True)
            elif before is not None:  # its times as they were: a refused command leaves no trace
                os.utime(out, ns=(before.st_atime_ns, before.st_mtime_ns))
            raise
    else:  # earlier results go with the recipe.yaml they were made with, never one without the other
        discard_results(out)
    write_text_atomic(out / "recipe.yaml", recipe.to_yaml())
    write_json_atomic(out / "versions.json", versions_record(recipe))
    return out


def write_json(path: Path, data: Any) -> None:
    """Write JSON atomically, so an interrupted run never leaves half a file."""
    write_json_atomic(path, data)


def missing_parts(run_dir: Path) -> list[str]:
    """The parts and tasks a run folder's versions.json records that no installed plugin provides
    now, each as "segmenter 'tail' (foci-tail 0.1.0)" or "task 'push-cube' (foci-plugin-example
    0.1.0)": what to install again to use the folder."""

    try:
        record = json.loads((Path(run_dir) / "versions.json").read_text())
        recorded = record.get("plugins", {})
    except (OSError, ValueError, AttributeError):
        return []
    registry = get_registry()
    out = []
    for kind, part in recorded.items() if isinstance(recorded, dict) else []:
        if not isinstance(part, dict) or kind not in registry.plugins:
            continue
        if part.get("name") not in registry.plugins[kind]:
            source = f"{part.get('distribution', '?')} {part.get('version', '')}".strip()
            out.append(f"{kind} '{part.get('name')}' ({source})")
    tasks = record.get("tasks", {}) if isinstance(record, dict) else {}
    for name, task in tasks.items() if isinstance(tasks, dict) else []:
        if name not in registry.tasks and isinstance(task, dict):
            source = f"{task.get('distribution', '?')} {task.get('version', '')}".strip()
            out.append(f"task '{name}' ({source})")
    return out


WARMUPS_FILE = "warmups.jsonl"


# What an evaluation leaves in its folder, and --fresh discards together: never some of it.
EVALUATED_FILE = "evaluated.json"  # which checkpoint (by content) played the rows of each task


EVALUATION_OUTPUTS = (
    RESULTS_FILE,
    SEEDS_FILE,
    WARMUPS_FILE,
    EVALUATED_FILE,
    "results.json",
    "report.md",
    "success.png",
)


def holds_results(run_dir: Path) -> bool:
    return any((run_dir / name).exists() for name in EVALUATION_OUTPUTS) or (run_dir / "episodes").is_dir()


def discard_results(run_dir: Path) -> None:
    """What --fresh discards of an evaluation: its rows with everything made from them."""
    import shutil

    for name in EVALUATION_OUTPUTS:
        (run_dir / name).unlink(missing_ok=True)
    shutil.rmtree(run_dir / "episodes", ignore_errors=True)
