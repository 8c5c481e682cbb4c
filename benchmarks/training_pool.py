"""Benchmark of the train stage on the cores: `foci train` of a few tasks with the serial executor
(one task after the other in the main process) against the local one (a pool of spawned
processes, one task each at a time), each the median of `--repeats` runs interleaved, with the
ratio to serial measured in the same invocation; and whether both trained the same weights.

    python benchmarks/training_pool.py [--recipe recipes/suite.yaml] [--tasks stack-cube,place-sphere]
        [--steps 600] [--repeats 3] [--workers 0] [--json]
        [--into docs/results/executors.md --section TITLE]

The demos and segments are made once, first (a run that is not timed); each timed run starts
from a copy of that folder without its checkpoints, so what is timed is training alone, as a
user waits for it: start-up, each worker's own start-up and the tasks' training. Every model
file's weights (its state dict, tensor by tensor) are compared with those of the untimed run.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from foci_core.results.pages import add_section_options, section_wanted, write_script_section

EXECUTORS = ("serial", "local")


def foci_train(recipe: Path, out: Path, sets: list[str]) -> float:
    """Wall seconds of one `foci train` process."""
    args = [sys.executable, "-m", "foci_cli", "train", str(recipe), "-o", str(out)]
    for value in sets:
        args += ["--set", value]
    started = time.perf_counter()
    proc = subprocess.run(args, capture_output=True, text=True)
    wall = time.perf_counter() - started
    if proc.returncode != 0:
        raise SystemExit(f"foci train {' '.join(sets)} failed:\n{proc.stderr[-3000:]}")
    return wall


def weights(run: Path, tasks: list[str]) -> dict[str, dict[str, str]]:
    """Task -> {model file: sha256 of its weights}. The files themselves differ between runs (the
    recipe they record names the executor; the metrics record seconds), the weights must not."""
    import torch

    out: dict[str, dict[str, str]] = {}
    for task in tasks:
        folder = run / "checkpoints" / task
        out[task] = {}
        for path in sorted(folder.rglob("*.pt")):
            state = torch.load(path, map_location="cpu", weights_only=False)["state_dict"]
            digest = hashlib.sha256()
            for key in sorted(state):
                digest.update(key.encode())
                digest.update(state[key].detach().contiguous().numpy().tobytes())
            out[task][path.relative_to(folder).as_posix()] = digest.hexdigest()
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recipe", type=Path, default=Path("recipes/suite.yaml"))
    parser.add_argument("--tasks", default="stack-cube,place-sphere")
    parser.add_argument("--steps", type=int, help="policy.training.steps (default: the recipe's)")
    parser.add_argument("--repeats", type=int, default=3, help="runs per executor (median reported)")
    parser.add_argument("--workers", type=int, default=0, help="local workers (0: one per core)")
    parser.add_argument("--json", action="store_true")
    add_section_options(parser, "the table")
    args = parser.parse_args(argv)
    into_page = section_wanted(parser, args)
    tasks = [t for t in args.tasks.split(",") if t]
    sets = [f"tasks=[{','.join(tasks)}]"] + ([f"policy.training.steps={args.steps}"] if args.steps else [])
    runs: dict[str, list[dict]] = {e: [] for e in EXECUTORS}
    with tempfile.TemporaryDirectory() as tmp:
        prepared = Path(tmp) / "prepared"
        print("collecting and segmenting the demos, training once (not timed)", file=sys.stderr)
        foci_train(args.recipe, prepared, [*sets, "executor.type=serial"])
        for repeat in range(args.repeats):  # interleaved, so a change in the machine's load hits both alike
            for executor in EXECUTORS:
                run = Path(tmp) / f"{executor}-{repeat}"
                shutil.copytree(prepared, run, ignore=shutil.ignore_patterns("checkpoints"))
                extra = [f"executor.type={executor}"] + ([f"executor.workers={args.workers}"] if args.workers else [])
                wall = foci_train(args.recipe, run, [*sets, *extra])
                runs[executor].append({"wall_s": wall, "weights": weights(run, tasks)})
                shutil.rmtree(run)
                print(f"[{repeat + 1}/{args.repeats}] {executor}: {wall:.1f} s", file=sys.stderr)
        reference = weights(prepared, tasks)
    figures = {}
    for executor, results in runs.items():
        figures[executor] = {
            "wall_s_median": round(statistics.median(r["wall_s"] for r in results), 1),
            "wall_s": [round(r["wall_s"], 1) for r in results],
            "same_weights_as_untimed_serial": all(r["weights"] == reference for r in results),
        }
    base = figures["serial"]["wall_s_median"]
    for executor in figures:
        figures[executor]["ratio_to_serial"] = round(figures[executor]["wall_s_median"] / base, 2)
    report = {
        "recipe": str(args.recipe),
        "tasks": tasks,
        "steps": args.steps,
        "repeats": args.repeats,
        "cpu_count": os.cpu_count(),
        "load_average_after": [round(x, 2) for x in os.getloadavg()],
        "executors": figures,
    }
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(markdown_table(report))
    if into_page:
        write_script_section(args.into, args.section, [sys.argv[0], *(argv or sys.argv[1:])], markdown_table(report))
    return 0


def markdown_table(report: dict) -> str:
    """The figures as a results-page table: one row per executor, its wall time against serial's."""
    steps = f"{report['steps']} steps" if report["steps"] else "the recipe's steps"
    lines = [
        f"`foci train {report['recipe']}` of {len(report['tasks'])} tasks ({', '.join(report['tasks'])}; "
        f"{steps}), demos and segments made beforehand, median of {report['repeats']} runs each, "
        f"{report['cpu_count']} cores (load average after: "
        f"{', '.join(str(x) for x in report['load_average_after'])}).",
        "",
        "| executor | wall s (median) | wall s (runs) | ratio to serial | same weights |",
        "|---|---|---|---|---|",
    ]
    for executor, f in report["executors"].items():
        lines.append(
            f"| {executor} | {f['wall_s_median']:.1f} | {', '.join(f'{w:.1f}' for w in f['wall_s'])} | "
            f"{f['ratio_to_serial']:.2f} | {'yes' if f['same_weights_as_untimed_serial'] else 'NO'} |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
