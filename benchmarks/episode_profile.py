"""Where an evaluation episode's wall time goes, per task: the median episode as `foci eval` sees
it, split into its parts (foci_core.running.stopwatch), against the policy's own compute and the floor
(the physics steps alone).

    python benchmarks/episode_profile.py --checkpoint runs/quickstart [--episodes 10] [--json]
    python benchmarks/episode_profile.py --tasks stack-cube,peg-insertion --work /tmp/prof
        [--tree before=/path/to/old/checkout --tree after=.] [--repeats 2]
        [--into docs/RESULTS.md --section TITLE]   # the table as a section of the results page

Each evaluation is a fresh `foci eval --executor serial` process run with FOCI_PROFILE=1, which
has every episode's row carry the seconds of each part: reset (the env's reset and scene
rebuild), camera set-up, render (taking and reading the camera's picture, cut into clouds),
perception (pose estimation, obstacles), inference (the model), planning (IK, collision
checks, RRT, time parameterisation), tracking (driving the arm, less its physics), physics (the
simulator's steps: the floor no policy avoids), scoring, garbage collection, and what no part
claimed (the policy's glue and bookkeeping). A second counted inside a nested part counts only
there, so the parts add up to the episode.

Without `--checkpoint`, each of `--tasks` gets a quickstart-sized checkpoint first (one demo, the
quickstart's model and training) under `--work`. `--tree NAME=PATH` runs the same evaluations
with the Foci source tree at PATH (another checkout, e.g. `git worktree add` of an older commit;
this machine's virtual environment), the trees interleaved repeat by repeat so that the
machine's load hits them alike; the rows of every tree are compared episode for episode.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from foci_core.results.pages import add_section_options, section_wanted, write_script_section
from foci_core.running.episode_rows import comparable_episodes, read_rows
from foci_core.running.replay_runs import eval_command
from foci_core.running.stopwatch import ENV_VAR, PARTS

FOCI = str(Path(sys.executable).with_name("foci"))
HERE = Path(__file__).resolve().parent.parent
COMPUTE = ("perception", "inference", "planning")  # the policy's own compute
COLUMNS = (*PARTS, "unclaimed")


def _env(tree: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    env[ENV_VAR] = "1"
    if tree.resolve() != HERE:  # that tree's packages first, ahead of this checkout's editable install
        env["PYTHONPATH"] = os.pathsep.join([str(tree), str(tree / "plugins"), env.get("PYTHONPATH", "")])
    return env


def _run(args: list[str], env: dict[str, str], cwd: Path) -> float:
    started = time.perf_counter()
    proc = subprocess.run(args, capture_output=True, text=True, env=env, cwd=cwd)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(args)} failed:\n{proc.stderr[-3000:]}")
    return time.perf_counter() - started


def train(task: str, work: Path) -> Path:
    """A quickstart-sized checkpoint for `task` (reused when `work` already holds one)."""
    out = work / "checkpoints" / task
    if not (out / "checkpoints").is_dir():
        _run(
            [
                FOCI,
                "run",
                str(HERE / "recipes" / "quickstart.yaml"),
                "--out",
                str(out),
                "--set",
                f"tasks=[{task}]",
                "--stage",
                "demos",
                "--stage",
                "segments",
                "--stage",
                "train",
            ],
            _env(HERE),
            HERE,
        )
    return out


def evaluate(tree: Path, checkpoint: Path, recipe: Path, episodes: int, out: Path, sets: list[str]) -> dict:
    args = eval_command(recipe, checkpoint, out, episodes, sets=sets)
    wall = _run(args, _env(tree), tree)
    rows = [row for _, row in read_rows(out / "results.jsonl")]
    return {"wall_s": wall, "rows": rows, "episodes": comparable_episodes(out / "results.jsonl")}


def task_figures(rows: list[dict]) -> dict:
    """Medians over the episodes of each part, of the episode, of the policy's compute."""
    profiles = [r["profile"] for r in rows]
    med = {c: statistics.median(p.get(c, 0.0) for p in profiles) for c in COLUMNS}
    med["episode"] = statistics.median(p["total"] for p in profiles)
    med["compute"] = statistics.median(sum(p.get(c, 0.0) for c in COMPUTE) for p in profiles)
    med["ratio"] = statistics.median(p["total"] / max(sum(p.get(c, 0.0) for c in COMPUTE), 1e-9) for p in profiles)
    med["success"] = sum(bool(r["success"]) for r in rows) / len(rows)
    return {k: round(v, 3) for k, v in med.items()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path, help="a trained run folder (its recipe and tasks)")
    parser.add_argument("--tasks", default="stack-cube", help="without --checkpoint: comma-separated tasks")
    parser.add_argument("--work", type=Path, default=Path("/tmp/foci-episode-profile"))
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=1, help="evaluations per task and tree, rows pooled")
    parser.add_argument(
        "--tree",
        action="append",
        default=[],
        metavar="NAME=PATH",
        help="a Foci source tree to profile (repeatable; default: this one)",
    )
    parser.add_argument("--set", action="append", default=[], dest="sets", help="passed to foci eval")
    parser.add_argument("--json", action="store_true")
    add_section_options(parser, "the table")
    args = parser.parse_args(argv)
    into_page = section_wanted(parser, args)
    trees = dict(t.split("=", 1) for t in args.tree) if args.tree else {"this tree": str(HERE)}
    trees = {name: Path(path).resolve() for name, path in trees.items()}
    if args.checkpoint:
        recipe = args.checkpoint / "recipe.yaml"
        tasks = (
            {t: args.checkpoint for t in json.loads((args.checkpoint / "seeds.json").read_text())["tasks"]}
            if (args.checkpoint / "seeds.json").is_file()
            else {"": args.checkpoint}
        )
    else:
        recipe = None
        tasks = {t: train(t, args.work) for t in args.tasks.split(",") if t}
    rows: dict[str, dict[str, list]] = {n: {t: [] for t in tasks} for n in trees}
    same: dict[str, bool] = {}
    for repeat in range(args.repeats):
        for task, checkpoint in tasks.items():
            reference = None
            for name, tree in trees.items():  # interleaved: the machine's load hits every tree alike
                sets = args.sets + ([f"tasks=[{task}]"] if task and args.checkpoint else [])
                result = evaluate(
                    tree,
                    checkpoint,
                    recipe or checkpoint / "recipe.yaml",
                    args.episodes,
                    args.work / "eval" / name.replace(" ", "_") / (task or "all"),
                    sets,
                )
                rows[name][task].extend(result["rows"])
                reference = reference or result["episodes"]
                same[task] = same.get(task, True) and result["episodes"] == reference
                print(
                    f"[{repeat + 1}/{args.repeats}] {task or 'all'} {name}: {result['wall_s']:.1f} s", file=sys.stderr
                )
    for name in trees:  # a checkpoint of several tasks: its rows split by task
        pooled = [r for rs in rows[name].values() for r in rs]
        rows[name] = {t: [r for r in pooled if r["task"] == t] for t in sorted({r["task"] for r in pooled})}
    report = {
        "episodes": args.episodes,
        "repeats": args.repeats,
        "cpu_count": os.cpu_count(),
        "load_average_after": [round(x, 2) for x in os.getloadavg()],
        "same_episodes": same if len(trees) > 1 else None,
        "trees": {n: {t: task_figures(rs) for t, rs in rows[n].items()} for n in trees},
    }
    table = markdown_table(report)
    print(json.dumps(report, indent=2) if args.json else table)
    if into_page:
        write_script_section(args.into, args.section, [sys.argv[0], *(argv or sys.argv[1:])], table)
    return 0


def markdown_table(report: dict) -> str:
    trees = report["trees"]
    lines = [
        f"Median seconds per episode over {report['episodes']} episodes x {report['repeats']} "
        f"evaluation(s) per task (`foci eval --executor serial`, FOCI_PROFILE=1), "
        f"{report['cpu_count']} cores (load average after: "
        f"{', '.join(str(x) for x in report['load_average_after'])}). Each part's median is "
        "taken on its own, so the parts need not add up to the median episode; compute is "
        "perception + inference + planning, ratio the episode over it (median of the "
        "episodes' ratios), physics the floor.",
        "",
    ]
    head = ["tree"] if len(trees) > 1 else []
    head += ["task", "success", "episode", *COLUMNS, "compute", "ratio"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, tasks in trees.items():
        for task, f in tasks.items():
            cells = [name] if len(trees) > 1 else []
            cells += [
                task,
                f"{f['success']:.2f}",
                f"{f['episode']:.2f}",
                *(f"{f[c]:.2f}" for c in COLUMNS),
                f"{f['compute']:.2f}",
                f"{f['ratio']:.1f}x",
            ]
            lines.append("| " + " | ".join(cells) + " |")
    if report["same_episodes"] is not None:
        lines += [
            "",
            "Episodes equal in every tree (rows less timings): "
            + ", ".join(f"{t or 'all'} {'yes' if ok else 'NO'}" for t, ok in report["same_episodes"].items()),
        ]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
