"""The order the two xdist workers take the test files in: the longest first.

With `--dist loadfile` a worker runs one file at a time, so the suite ends when the worker that
drew the last long file does. xdist's own order (most tests first) sends a file of three long
learning runs or one of seventeen simulated tasks out last, and the other worker idles while it
runs. Taking the files longest first (the longest-processing-time rule) leaves only short files
for the end. The seconds come from `tests/durations.json`; a file not listed there goes first,
since a new file may be a long one. Refresh the list after adding or changing long tests:

    FOCI_RECORD_DURATIONS=1 .venv/bin/python -m pytest

which rewrites the seconds of every file it ran and keeps the others.
"""

from __future__ import annotations

import json
import os
from collections import defaultdict
from pathlib import Path

DURATIONS = Path(__file__).with_name("durations.json")
RECORD = "FOCI_RECORD_DURATIONS"


def _file_of(nodeid: str) -> str:
    return nodeid.split("::", 1)[0]


def recorded() -> dict[str, float]:
    try:
        return {str(k): float(v) for k, v in json.loads(DURATIONS.read_text()).items()}
    except (OSError, ValueError):
        return {}


def longest_first(items: list) -> None:
    """Reorder `items` in place: by file, the files with the most recorded seconds first, each
    file's tests kept together and in their own order."""
    seconds = recorded()
    first_seen: dict[str, int] = {}
    for index, item in enumerate(items):
        first_seen.setdefault(_file_of(item.nodeid), index)

    def key(item) -> tuple[float, int]:
        name = _file_of(item.nodeid)
        return (-seconds.get(name, float("inf")), first_seen[name])

    items.sort(key=key)  # stable: a file's tests keep their order


class Recorder:
    """Sums each file's setup, call and teardown seconds as the reports come in (in the
    controlling process, from both workers) and merges them into `tests/durations.json`."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)

    def add(self, report) -> None:
        self.seconds[_file_of(report.nodeid)] += float(report.duration)

    def save(self) -> None:
        merged = {**recorded(), **{name: round(s, 2) for name, s in self.seconds.items()}}
        DURATIONS.write_text(json.dumps(dict(sorted(merged.items())), indent=1) + "\n")


def recording() -> bool:
    return os.environ.get(RECORD, "") not in ("", "0")
