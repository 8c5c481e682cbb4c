"""Which episodes a run folder evaluates, and its results.jsonl.

Seeds: episode i of run r has seed `evaluation.seed + RUN_SEED_STRIDE * r + i`. More episodes
extend every run's list, more runs add lists, and no seed is ever in two runs, whatever the
numbers were before. `<run>/seeds.json` records the list; resuming with other `--episodes` or
`--runs` extends or shortens it (and says so), and refuses where results on disk would be dropped
or were made with other seeds.

results.jsonl has one JSON object per episode, appended as each episode ends. Its last line may
be cut short by a kill: that line is ignored (the episode runs again on resume). Any other line
that is not an episode's object is reported by its line number.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from foci_core.errors import DataFileError, RecipeError
from foci_core.files import json_text, write_json_atomic
from foci_core.recipes.sections import RUN_SEED_STRIDE

SEEDS_FILE = "seeds.json"
RESULTS_FILE = "results.jsonl"
# key -> accepted type(s) of a results line (bool is not accepted where an int is meant)
ROW_FIELDS: dict[str, tuple[type, ...]] = {
    "task": (str,),
    "run": (int,),
    "episode": (int,),
    "seed": (int,),
    "success": (bool,),
}
# key -> (accepted types, what is expected) of the other keys an episode's line may have
OPTIONAL_FIELDS: dict[str, tuple[tuple[type, ...], str]] = {
    "seconds": ((int, float, type(None)), "a number of seconds"),
    "failure": ((str, type(None)), "a failure category (text) or null"),
    "reason": ((str, type(None)), "text"),
    "info": ((dict,), "a JSON object"),
    "privileged_reads": ((dict,), "a JSON object"),
}
ROW_HINT = (
    "each line is one episode's JSON object with task, run, episode, seed and success; "
    "delete the line to run that episode again, or pass --fresh to start over"
)


def episode_seed(first_seed: int, run: int, episode: int) -> int:
    return first_seed + RUN_SEED_STRIDE * run + episode


def seed_lists(first_seed: int, episodes: int, runs: int) -> list[list[int]]:
    return [[episode_seed(first_seed, r, i) for i in range(episodes)] for r in range(runs)]


@dataclass(frozen=True)
class SeedList:
    """The seeds of an evaluation: `episodes` per run, `runs` runs, from `first_seed`."""

    first_seed: int
    episodes: int
    runs: int

    def seed(self, run: int, episode: int) -> int:
        return episode_seed(self.first_seed, run, episode)

    def lists(self) -> list[list[int]]:
        return seed_lists(self.first_seed, self.episodes, self.runs)


@dataclass(frozen=True)
class Episode:
    """One episode to evaluate: `episode` is its index within `run`."""

    task: str
    run: int
    episode: int
    seed: int

    @property
    def key(self) -> tuple[str, int, int]:
        return (self.task, self.run, self.episode)


# ---------------------------------------------------------------------------- results.jsonl


def _row_problem(row: Any) -> str | None:
    if not isinstance(row, dict):
        return f"expected a JSON object, got {type(row).__name__}"
    for key, types in ROW_FIELDS.items():
        if key not in row:
            return f"no '{key}'"
        value = row[key]
        if not isinstance(value, types) or (bool not in types and isinstance(value, bool)):
            return f"'{key}' is {value!r}, expected {' or '.join(t.__name__ for t in types)}"
    for key in ("run", "episode"):
        if row[key] < 0:
            return f"'{key}' is {row[key]}, expected 0 or more"
    for key, (types, expected) in OPTIONAL_FIELDS.items():
        value = row.get(key)
        if key in row and (not isinstance(value, types) or isinstance(value, bool) and bool not in types):
            return f"'{key}' is {value!r}, expected {expected}"
    seconds = row.get("seconds")
    if seconds is not None and not (math.isfinite(seconds) and seconds >= 0):
        return f"'seconds' is {seconds!r}, expected a finite number of 0 or more"
    if row["success"] and row.get("failure") is not None:
        return f"'failure' is {row['failure']!r} in a successful episode, expected null"
    return None


def read_rows(path: Path) -> list[tuple[int, dict[str, Any]]]:
    """(line number, row) of every episode in `path` ([] if it does not exist), checked: a line
    of the wrong shape or an episode written twice raises DataFileError naming the line."""
    if not path.is_file():
        return []
    try:
        text = path.read_text()
    except UnicodeDecodeError as exc:
        raise DataFileError(f"{path}: not a results file (not UTF-8 text: {exc.reason})") from None
    lines = text.split("\n")
    complete = lines[:-1]  # the text after the last newline is a line still being (or cut short while) written
    rows: list[tuple[int, dict[str, Any]]] = []
    seen: dict[tuple[str, int, int], int] = {}
    for number, line in enumerate(complete, start=1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError as exc:
            raise DataFileError(f"{path}:{number}: not JSON ({exc.msg}); {ROW_HINT}") from None
        problem = _row_problem(row)
        if problem:
            raise DataFileError(f"{path}:{number}: {problem}; {ROW_HINT}")
        key = (row["task"], row["run"], row["episode"])
        if key in seen:
            raise DataFileError(
                f"{path}:{number}: task '{key[0]}' run {key[1]} episode {key[2]} is already on "
                f"line {seen[key]}; {ROW_HINT}"
            )
        seen[key] = number
        rows.append((number, row))
    return rows


def comparable_episodes(path: Path) -> dict[tuple[str, int, int], dict[str, Any]]:
    """The episodes of a results file by (task, run, episode), less their timings (`seconds`,
    `info.plan_seconds`, a FOCI_PROFILE `profile`): what two executors running the same seeds
    must agree on exactly."""
    out = {}
    for _, row in read_rows(path):
        row = dict(row)
        row.pop("seconds", None)
        row.pop("profile", None)
        if isinstance(row.get("info"), dict):
            row["info"] = {k: v for k, v in row["info"].items() if k != "plan_seconds"}
        out[(row["task"], row["run"], row["episode"])] = row
    return out


def drop_partial_line(path: Path) -> None:
    """A run killed mid-write can leave half a line; cut it so the next line starts clean."""
    if not path.exists():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        path.write_bytes(data[: data.rfind(b"\n") + 1])


class ResultsSink:
    """Appends one line per finished episode, flushed at once; the file is created with its
    first line, so an evaluation that fails before any episode leaves no results behind."""

    def __init__(self, path: Path):
        self.path = path
        self._file: int | None = None

    def write(self, row: dict[str, Any]) -> None:
        if self._file is None:
            self._file = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        # one write of the whole line, appended: a kill leaves the line whole or cut short (which
        # `drop_partial_line` cuts off), never interleaved with another
        data = (json_text(row, indent=None) + "\n").encode()
        fd = self._file
        written = os.write(fd, data)
        if written != len(data):  # a short write (a full disk): the rest, or the OSError behind it
            os.write(fd, data[written:])
        os.fsync(fd)

    def close(self) -> None:
        if self._file is not None:
            os.close(self._file)
            self._file = None


# ---------------------------------------------------------------------------- the seed list


def _recorded_shape(run_dir: Path) -> tuple[int, int] | None:
    path = run_dir / SEEDS_FILE
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
        return int(data["episodes"]), int(data["runs"])
    except (ValueError, KeyError, TypeError):
        return None  # unreadable: the rows on disk are checked against the new list anyway


def plan_episodes(
    run_dir: Path,
    tasks: Iterable[str],
    seeds: SeedList,
    rows: list[tuple[int, dict[str, Any]]],
    say: Callable[[str], None],
) -> list[Episode]:
    """Every episode of the seed list `seeds` per task, after checking that the results already
    in `run_dir` belong to it; writes seeds.json. Refuses (RecipeError) when a result on disk
    lies outside the list or has another seed than the list gives it."""
    tasks = list(tasks)
    check_rows(run_dir, tasks, seeds, rows)
    episodes, runs = seeds.episodes, seeds.runs
    before = _recorded_shape(run_dir)
    if before is None and rows:
        before = (max(r["episode"] for _, r in rows) + 1, max(r["run"] for _, r in rows) + 1)
    if before is not None and before != (episodes, runs):
        change = "extending" if episodes >= before[0] and runs >= before[1] else "changing"
        say(
            f"{change} the seed list of {run_dir}: {before[0]} episodes x {before[1]} runs -> {episodes} x "
            f"{runs} (the same seeds; {len(rows)} episodes already done)"
        )
    write_json_atomic(
        run_dir / SEEDS_FILE,
        {
            "rule": f"seed of episode i in run r = {seeds.first_seed} + {RUN_SEED_STRIDE} * r + i",
            "first_seed": seeds.first_seed,
            "episodes": episodes,
            "runs": runs,
            "tasks": tasks,
            "seeds": seeds.lists(),
        },
    )
    return [
        Episode(task, run, index, seed)
        for task in tasks
        for run, run_seeds in enumerate(seeds.lists())
        for index, seed in enumerate(run_seeds)
    ]


def check_rows(run_dir: Path, tasks: Iterable[str], seeds: SeedList, rows: list[tuple[int, dict[str, Any]]]) -> None:
    """Refuse (RecipeError) results of `run_dir` that the seed list `seeds` does not hold:
    beyond it, of another task, or played with another seed. What an evaluation refuses to
    resume, a report refuses to summarise."""
    tasks = list(tasks)
    results = run_dir / RESULTS_FILE
    episodes, runs = seeds.episodes, seeds.runs
    beyond = [(n, r) for n, r in rows if r["run"] >= runs or r["episode"] >= episodes]
    if beyond:
        most_runs = max(r["run"] for _, r in rows) + 1
        most_episodes = max(r["episode"] for _, r in rows) + 1
        raise RecipeError(
            f"{run_dir} holds results of {most_episodes} episodes x {most_runs} runs; "
            f"{episodes} x {runs} would leave {len(beyond)} of them out of the summary: pass "
            f"--episodes {max(episodes, most_episodes)} --runs {max(runs, most_runs)} (or more), "
            "or --fresh to discard them, or --out for another folder"
        )
    for number, row in rows:
        expected = seeds.seed(row["run"], row["episode"])
        if row["task"] not in tasks:
            raise RecipeError(
                f"{results}:{number}: an episode of task '{row['task']}', which this recipe "
                "does not evaluate; pass --fresh to discard these results"
            )
        if row["seed"] != expected:
            raise RecipeError(
                f"{results}:{number}: run {row['run']} episode {row['episode']} was played with "
                f"seed {row['seed']}, but the seed list gives it {expected} (results of an "
                "older Foci, whose runs could share seeds); pass --fresh to discard them"
            )
