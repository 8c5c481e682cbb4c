"""Output paths, checked before the work starts, and files written atomically.

Every command that writes checks each output path first (`check_output_file`,
`check_output_folder`): a directory where a file goes, a file where a folder goes, or a place
the system will not let us write is refused in one line before anything is simulated or
trained. Every file is then written under a temporary name beside its final one and renamed
when complete (`atomic_output`, `write_text_atomic`, `write_json_atomic`), so an interruption
leaves the old file or the new one, never half of one.
"""

from __future__ import annotations

import errno
import hashlib
import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from foci_core.errors import DataFileError, FociError


class OutputPathError(FociError):
    """An output path that cannot be written; found before any work is done."""


def _label(path: Path, option: str | None) -> str:
    return f"{option} {path}" if option else str(path)


def _first_existing(path: Path) -> Path:
    """`path` itself or its nearest ancestor that exists (what must accept new entries)."""
    current = path
    while not os.path.lexists(current):
        parent = current.parent
        if parent == current:
            break
        current = parent
    return current


def _probe_writable(folder: Path, label: str) -> None:
    """Create and remove a file in `folder`: the only check that holds for root, read-only
    mounts and /proc alike (os.access answers for permissions only). The folder's times are
    put back, so a refused command leaves no trace at all."""
    before = os.stat(folder)
    try:
        fd, probe = tempfile.mkstemp(prefix=".foci-probe-", dir=folder)
    except OSError as exc:
        raise OutputPathError(f"{label}: cannot write in {folder}: {exc.strerror or exc}") from None
    os.close(fd)
    os.unlink(probe)
    try:
        os.utime(folder, ns=(before.st_atime_ns, before.st_mtime_ns))
    except OSError:
        pass


def _check_parents(path: Path, label: str) -> None:
    anchor = _first_existing(path.parent)
    if not anchor.is_dir():
        raise OutputPathError(f"{label}: {anchor} is a file, not a folder; choose another path")
    _probe_writable(anchor, label)


def check_output_file(path: str | Path, option: str | None = "--out", suffixes: Sequence[str] | None = None) -> Path:
    """Refuse, before the work, a file output that cannot be written: a folder already there,
    a file where one of its folders goes, a place the system refuses, or a wrong suffix."""
    path = Path(path)
    label = _label(path, option)
    if path.is_dir():
        example = path / ("out" + (suffixes[0] if suffixes else ""))
        raise OutputPathError(f"{label} is a folder; give a file name (e.g. {example})")
    if suffixes and path.suffix.lower() not in suffixes:
        raise OutputPathError(f"{label}: expected a file name ending in {' or '.join(suffixes)}")
    if path.name in ("", ".", ".."):
        raise OutputPathError(f"{label}: give a file name")
    if os.path.lexists(path) and not path.is_file():
        raise OutputPathError(f"{label} exists and is not a regular file")
    _check_parents(path, label)
    note_output(path.parent)
    return path


def check_output_folder(path: str | Path, option: str | None = "--out") -> Path:
    """Refuse, before the work, a folder output that cannot be written: a file already there
    (or where one of its parents goes), or a place the system refuses."""
    path = Path(path)
    label = _label(path, option)
    if os.path.lexists(path) and not path.is_dir():
        raise OutputPathError(f"{label} is a file, not a folder; give a folder (it is created if missing)")
    if path.is_dir():
        _probe_writable(path, label)
    else:
        _check_parents(path, label)
    note_output(path)
    return path


def temporary_name(path: Path) -> Path:
    """A hidden name beside `path` that keeps its suffix (matplotlib and h5py go by it)."""
    return path.with_name(f".{path.stem}.partial-{os.getpid()}{path.suffix}")


@contextmanager
def atomic_output(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path to write `path`'s content to; on success it replaces `path` in
    one rename, on any error (or Ctrl-C) it is removed and `path` is left as it was."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_name(path)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if os.path.lexists(tmp):
            os.unlink(tmp)


def write_text_atomic(path: str | Path, text: str) -> Path:
    with atomic_output(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
    return Path(path)


def finite_json(data: Any) -> Any:
    """`data` with every NaN or infinite number as null: JSON has no NaN, and a reader (jq, a
    browser, another language) refuses the `NaN` Python's json writes by default."""
    if isinstance(data, float):
        return data if math.isfinite(data) else None
    if isinstance(data, dict):
        return {k: finite_json(v) for k, v in data.items()}
    if isinstance(data, (list, tuple)):
        return [finite_json(v) for v in data]
    if hasattr(data, "item") and hasattr(data, "dtype") and getattr(data, "shape", None) == ():  # numpy scalar
        return finite_json(data.item())
    return data


def json_text(data: Any, indent: int | None = 2) -> str:
    """Strict JSON of `data` (non-finite numbers as null; what json cannot write, as text)."""
    return json.dumps(finite_json(data), indent=indent, default=str, allow_nan=False)


def write_json_atomic(path: str | Path, data: Any) -> Path:
    return write_text_atomic(path, json_text(data) + "\n")


def file_sha256(path: str | Path) -> str:
    """The hex sha256 of a file's bytes, read in blocks (checkpoints are large)."""
    digest = hashlib.sha256()
    with Path(path).open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def read_json_object(path: str | Path) -> dict[str, Any] | None:
    """A JSON object Foci wrote (a stage's record), or None when the file is unreadable, not
    JSON or not an object: the caller makes it again instead of failing on it."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def read_json_record(path: str | Path, remedy: str, damage: str = "not readable JSON") -> Any:
    """A JSON record Foci wrote, or one line naming the file, what is wrong with it and what to
    do (`remedy`) when it cannot be read."""
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise DataFileError(f"{path}: {damage} ({type(exc).__name__}); {remedy}") from None


# ---------------------------------------------------------------------------- whose fault

# What libraries raise for a file whose bytes are not what they read (JSON, text, pickles, zip
# archives such as torch's checkpoints), when a plugin reads one.
_DAMAGED_TEXTS = (
    "pytorchstreamreader failed",
    "failed finding central directory",
    "invalid load key",
    "unpickling",
    "truncated",
)


def damaged_file(exc: BaseException) -> bool:
    """Whether `exc` is what reading a damaged file raises (a plugin reading its checkpoint,
    say): the input's fault, not the plugin's."""
    import pickle
    import zipfile

    if isinstance(
        exc, (json.JSONDecodeError, UnicodeDecodeError, EOFError, zipfile.BadZipFile, pickle.UnpicklingError)
    ):
        return True
    return isinstance(exc, RuntimeError) and any(t in str(exc).lower() for t in _DAMAGED_TEXTS)


# Output folders the command writes to: where a failure to write is looked for first.
_OUTPUTS: set[Path] = set()
LOW_SPACE_BYTES = 64 * 1024 * 1024
_SPACE_ERRNOS = (errno.ENOSPC, getattr(errno, "EDQUOT", errno.ENOSPC))
_MEMORY_TEXTS = ("out of memory", "can't allocate memory", "cannot allocate memory", "bad_alloc")
_WRITE_TEXTS = ("no space left on device", "file write failed", "disk quota exceeded")


def note_output(path: str | Path) -> None:
    """Remember a folder this command writes into (for `environment_fault`)."""
    _OUTPUTS.add(Path(path))


def _chain(exc: BaseException) -> list[BaseException]:
    out: list[BaseException] = []
    link: BaseException | None = exc
    while link is not None and link not in out and len(out) < 20:
        out.append(link)
        link = link.__cause__ or link.__context__
    return out


def _low_space() -> str | None:
    for folder in sorted(_OUTPUTS):
        anchor = _first_existing(folder)
        try:
            free = shutil.disk_usage(anchor).free
        except OSError:
            continue
        if free < LOW_SPACE_BYTES:
            return f"the disk holding {folder} is full ({free // (1024 * 1024)} MB free)"
    return None


def environment_fault(exc: BaseException) -> str | None:
    """What about this machine made `exc` happen (a full disk, exhausted memory), in one
    phrase; None when it is not the machine's fault. Libraries raise these under their own
    types (torch: RuntimeError "file write failed"), so the cause chain, the message and the
    free space of the command's output folders are all looked at."""
    for link in _chain(exc):
        if isinstance(link, MemoryError):
            return "out of memory (MemoryError): free memory, or use smaller settings"
        if isinstance(link, OSError) and link.errno in _SPACE_ERRNOS:
            where = f" at {link.filename}" if link.filename else ""
            return f"no space left on the disk{where}"
        text = str(link).lower()
        if any(t in text for t in _MEMORY_TEXTS):
            return f"out of memory ({type(link).__name__}: {str(link).strip().splitlines()[0][:200]})"
        if any(t in text for t in _WRITE_TEXTS):
            return _low_space() or f"a file could not be written ({str(link).strip().splitlines()[0][:200]})"
    return None
