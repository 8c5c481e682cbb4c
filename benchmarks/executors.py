"""Benchmark of the evaluation executors: the wall time of one small `foci eval`, serial against
a local process pool and a local Ray instance, each the median of `--repeats` runs, with the
ratios to serial measured in the same invocation; and whether every executor gave the same
episodes (timings aside).

    python benchmarks/executors.py --checkpoint runs/quickstart [--episodes 12] [--repeats 3] [--workers 0] [--json]
        [--into docs/results/executors.md --section TITLE]   # the table as a section of the results page

`--checkpoint` is a trained run folder (`foci run recipes/quickstart.yaml` makes runs/quickstart;
`--recipe` defaults to its recipe.yaml). Each run is a fresh `foci eval` process, so its wall
time includes what a user waits for: start-up, each worker's simulator warm-up (paid once per
worker, in parallel) and the episodes; the figures per worker come from warmups.jsonl.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from foci_core.results.pages import add_section_options, section_wanted, write_script_section
from foci_core.running.episode_rows import comparable_episodes, read_rows
from foci_core.running.replay_runs import eval_command

EXECUTORS = ("serial", "local", "ray")


def one_eval(recipe: Path, checkpoint: Path, executor: str, episodes: int, workers: int, out: Path) -> dict:
    args = eval_command(recipe, checkpoint, out, episodes, executor=executor, sets=[f"executor.workers={workers}"])
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}  # ray: a local instance
    started = time.perf_counter()
    proc = subprocess.run(args, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - started
    if proc.returncode != 0:
        raise SystemExit(f"{executor}: foci eval failed:\n{proc.stderr[-3000:]}")
    warmups = [json.loads(text_line)["seconds"] for text_line in (out / "warmups.jsonl").read_text().splitlines()]
    seconds = [row["seconds"] for _, row in read_rows(out / "results.jsonl")]
    return {
        "wall_s": wall,
        "warmups_s": warmups,
        "episode_s_median": statistics.median(seconds),
        "episodes": comparable_episodes(out / "results.jsonl"),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path, default=Path("runs/quickstart"))
    parser.add_argument("--recipe", type=Path, help="default: <checkpoint>/recipe.yaml")
    parser.add_argument("--episodes", type=int, default=12)
    parser.add_argument("--repeats", type=int, default=3, help="runs per executor (median reported)")
    parser.add_argument("--workers", type=int, default=0, help="local/ray workers (0: one per core)")
    parser.add_argument("--executors", default=",".join(EXECUTORS))
    parser.add_argument("--json", action="store_true")
    add_section_options(parser, "the table")
    args = parser.parse_args(argv)
    into_page = section_wanted(parser, args)
    recipe = args.recipe or args.checkpoint / "recipe.yaml"
    executors = [e for e in args.executors.split(",") if e]
    runs: dict[str, list[dict]] = {e: [] for e in executors}
    with tempfile.TemporaryDirectory() as tmp:
        for repeat in range(args.repeats):  # interleaved, so a change in the machine's load hits all alike
            for executor in executors:
                result = one_eval(recipe, args.checkpoint, executor, args.episodes, args.workers, Path(tmp) / executor)
                runs[executor].append(result)
                print(f"[{repeat + 1}/{args.repeats}] {executor}: {result['wall_s']:.1f} s", file=sys.stderr)
    reference = runs[executors[0]][0]["episodes"]
    figures = {}
    for executor, results in runs.items():
        wall = statistics.median(r["wall_s"] for r in results)
        figures[executor] = {
            "wall_s_median": round(wall, 1),
            "wall_s": [round(r["wall_s"], 1) for r in results],
            "workers": len(results[0]["warmups_s"]),
            "warmup_s_median": round(statistics.median(w for r in results for w in r["warmups_s"]), 1),
            "episode_s_median": round(statistics.median(r["episode_s_median"] for r in results), 2),
            "same_episodes_as_first": all(r["episodes"] == reference for r in results),
        }
    base = figures[executors[0]]["wall_s_median"]
    for executor in figures:
        figures[executor]["ratio_to_" + executors[0]] = round(figures[executor]["wall_s_median"] / base, 2)
    report = {
        "episodes": args.episodes,
        "repeats": args.repeats,
        "cpu_count": os.cpu_count(),
        "load_average_after": [round(x, 2) for x in os.getloadavg()],
        "executors": figures,
    }
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(
            f"{args.episodes} episodes, median of {args.repeats}, {os.cpu_count()} cores "
            f"(load average after: {report['load_average_after']})"
        )
        print(f"{'executor':<8} {'wall s':>8} {'ratio':>6} {'workers':>7} {'warm-up s':>9} {'episode s':>9}  same")
        for executor, f in figures.items():
            print(
                f"{executor:<8} {f['wall_s_median']:>8.1f} {f['ratio_to_' + executors[0]]:>6.2f} {f['workers']:>7} "
                f"{f['warmup_s_median']:>9.1f} {f['episode_s_median']:>9.2f}  {f['same_episodes_as_first']}"
            )
    if into_page:
        write_script_section(
            args.into, args.section, [sys.argv[0], *(argv or sys.argv[1:])], markdown_table(report, executors[0])
        )
    return 0


def markdown_table(report: dict, reference: str) -> str:
    """The figures as a results-page table: one row per executor, its wall time against the first's."""
    lines = [
        f"`foci eval` of {report['episodes']} episodes, median of {report['repeats']} runs each, "
        f"{report['cpu_count']} cores (load average after: "
        f"{', '.join(str(x) for x in report['load_average_after'])}).",
        "",
        f"| executor | wall s (median) | wall s (runs) | ratio to {reference} | workers | warm-up s | "
        "episode s | same episodes |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for executor, f in report["executors"].items():
        lines.append(
            f"| {executor} | {f['wall_s_median']:.1f} | {', '.join(f'{w:.1f}' for w in f['wall_s'])} | "
            f"{f['ratio_to_' + reference]:.2f} | {f['workers']} | {f['warmup_s_median']:.1f} | "
            f"{f['episode_s_median']:.2f} | {'yes' if f['same_episodes_as_first'] else 'NO'} |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
