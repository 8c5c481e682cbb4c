"""Whether two run folders played the same episodes alike: for every (task, seed) in both
`results.jsonl` files, the same success and the same failure category.

    python benchmarks/compare_episodes.py RUN_A RUN_B [--json]

Used to check that episodes carried into a run folder from an older commit are what the current
code plays: evaluate a few of them again into a new folder (`foci eval -c ... -o NEW`) and
compare it with the folder they were carried into.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path

from foci_core.errors import FociError
from foci_core.running.episode_rows import read_rows


def episodes(folder: Path) -> dict[tuple[str, int], dict]:
    path = folder / "results.jsonl"
    if not path.is_file():
        sys.exit(f"error: {folder}: no results.jsonl")
    try:
        rows = read_rows(path)  # checked as `foci report` checks them
    except FociError as exc:
        sys.exit(f"error: {exc}")
    return {(r["task"], int(r["seed"])): r for _, r in rows}


def compare(a: Path, b: Path) -> dict:
    left, right = episodes(a), episodes(b)
    common = sorted(set(left) & set(right))
    differ = [
        {
            "task": t,
            "seed": s,
            "first": [left[t, s]["success"], left[t, s]["failure"]],
            "second": [right[t, s]["success"], right[t, s]["failure"]],
        }
        for t, s in common
        if (left[t, s]["success"], left[t, s]["failure"]) != (right[t, s]["success"], right[t, s]["failure"])
    ]
    return {"common": len(common), "per_task": dict(Counter(t for t, _ in common)), "differ": differ}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("first", type=Path)
    parser.add_argument("second", type=Path)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    result = compare(args.first, args.second)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        tasks = ", ".join(f"{t} {n}" for t, n in result["per_task"].items())
        print(
            f"{result['common']} episodes in both ({tasks}); "
            f"{result['common'] - len(result['differ'])} alike in success and failure category"
        )
        for row in result["differ"]:
            print(f"  {row['task']} seed {row['seed']}: {row['first']} against {row['second']}")
    return 1 if result["differ"] else 0


if __name__ == "__main__":
    sys.exit(main())
