"""The paper's segment studies on the ManiSkill suite, from one demo file per task.

Three tables, in markdown, as docs/results/segmentation.md prints them:
1. cross-demo trajectory variability (the paper's appendix table): the translation (cm) and
   rotation (deg) std of the full TCP trajectories in the world against those of the GOI and
   OOI interaction segments in their object frames, and the reduction in %, over every demo of
   each file (the paper: 30 per task);
2. interaction interval lengths (frames) per task and kind, mean and std over the demos;
3. the penalty calibration over the suite (`foci calibrate penalty`'s score) on a development
   set: the last `--calibration-demos` demos of each file, disjoint from the first ones that the
   suite's recipes train on (the paper: 10 per task, beta = 0.6). Its figure goes to `--plot`.

The segmenter is the suite's (PELT, penalty 0.6, its defaults otherwise) on the poses the demo
file holds, i.e. the simulator's. Demo files come from `foci demos collect`:

    foci demos collect --task stack-cube --num 30 -o demos30/stack-cube.h5   # ... one per task
    python benchmarks/segment_variance.py demos30/*.h5 --plot docs/results/penalty-calibration.png \
        --into docs/results/segmentation.md --section "Segments across 30 demos per task"
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

from foci_core.results.pages import add_section_options, section_wanted, write_script_section

# the paper's averages over RLBench-18 (appendix), shown beside ours
PAPER_REDUCTION_PCT = {"GOI": (78.6, 90.5), "OOI": (73.4, 92.3)}
PAPER_BETA = 0.6


def _cell(x: float | None, digits: int = 2) -> str:
    return "—" if x is None else f"{x:.{digits}f}"


def _mean(values: list[float | None]) -> float | None:
    known = [v for v in values if v is not None]
    return float(np.mean(known)) if known else None


def variability_table(reports: list[dict]) -> list[str]:
    lines = [
        "| task | demos | full t (cm) | full r (deg) | GOI t (cm) | GOI r (deg) | GOI t / r reduction (%) "
        "| OOI t (cm) | OOI r (deg) | OOI t / r reduction (%) |",
        "|---" * 10 + "|",
    ]
    reductions: dict[str, list[list[float | None]]] = {"GOI": [[], []], "OOI": [[], []]}
    for r in reports:
        cells = [r["task"], str(r["demos"]), _cell(r["full"]["translation_cm"]), _cell(r["full"]["rotation_deg"])]
        for kind in ("GOI", "OOI"):
            k = r["kinds"].get(kind)
            if k is None:
                cells += ["—", "—", "—"]
                continue
            reductions[kind][0].append(k["translation_reduction_pct"])
            reductions[kind][1].append(k["rotation_reduction_pct"])
            cells += [
                _cell(k["translation_cm"]),
                _cell(k["rotation_deg"]),
                f"{_cell(k['translation_reduction_pct'], 1)} / {_cell(k['rotation_reduction_pct'], 1)}",
            ]
        lines.append("| " + " | ".join(cells) + " |")
    mean = ["**mean**", "", "", ""]
    paper = ["paper (RLBench-18)", "30", "", ""]
    for kind in ("GOI", "OOI"):
        t, rot = (_mean(v) for v in reductions[kind])
        mean += ["", "", f"**{_cell(t, 1)} / {_cell(rot, 1)}**"]
        paper += ["", "", f"{PAPER_REDUCTION_PCT[kind][0]} / {PAPER_REDUCTION_PCT[kind][1]}"]
    lines.append("| " + " | ".join(mean) + " |")
    lines.append("| " + " | ".join(paper) + " |")
    return lines


def intervals_table(reports: list[dict]) -> list[str]:
    lines = ["| task | kind | segments | mean (frames) | std | min | max | of its subtask (mean) |", "|---" * 8 + "|"]
    for r in reports:
        for kind, v in r["kinds"].items():
            lines.append(
                f"| {r['task']} | {kind} | {v['count']} | {v['mean']:.1f} | {v['std']:.1f} | "
                f"{v['min']} | {v['max']} | {v['fraction_mean']:.2f} |"
            )
    return lines


def calibration_table(result: dict) -> list[str]:
    names = [t["task"] for t in result["tasks"]]
    lines = ["| beta | mean score | " + " | ".join(names) + " |", "|---" * (2 + len(names)) + "|"]
    for i, value in enumerate(result["values"]):
        mark = " (best)" if value == result["best_value"] else ""
        if "in_use" in result and value == result["in_use"]["value"]:
            mark += " (in use)"
        cells = [
            f"{value}{mark}",
            f"{result['mean_score'][i]:.3f}",
            *[f"{t['sweep'][i]['score']:.2f} ({t['sweep'][i]['interval_frames']:.0f} fr)" for t in result["tasks"]],
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="+", type=Path, help="demo files, one per task")
    parser.add_argument(
        "--recipe",
        type=Path,
        default=Path(__file__).resolve().parents[1] / "recipes" / "suite.yaml",
        help="the recipe whose PELT penalty tables 1 and 2 use and the figure marks as in use",
    )
    parser.add_argument("--penalty", type=float, help="PELT penalty of tables 1 and 2 (default: the recipe's)")
    parser.add_argument(
        "--calibration-demos",
        type=int,
        default=10,
        help="the last this many demos of each file are the calibration's development set",
    )
    parser.add_argument("--waypoints", type=int, default=50)
    parser.add_argument("--plot", type=Path, help="write the calibration figure here (PNG)")
    add_section_options(parser)
    args = parser.parse_args(argv)
    into_page = section_wanted(parser, args)

    from foci_core.data.inputs import build_part, group_by_task, read_demo_file
    from foci_segmentation.analysis import intervals, variability
    from foci_segmentation.calibration import DEFAULT_BETAS, calibrate, value_in_use
    from foci_segmentation.plotting import plot_calibration

    in_use = value_in_use("pelt", "penalty", str(os.path.relpath(args.recipe)))
    if args.penalty is None:
        args.penalty = in_use["value"]

    groups = []
    for path in args.files:
        groups.extend(group_by_task(read_demo_file(path), 2, "a spread across demos", path))
    segmenter = build_part("segmenter", "pelt", [f"penalty={args.penalty}"])
    spread = [variability(demos, task, segmenter, args.waypoints) for task, demos in groups]
    lengths = [intervals(demos, task, segmenter) for task, demos in groups]
    development = [(task, demos[-args.calibration_demos :]) for task, demos in groups]
    at = {beta: build_part("segmenter", "pelt", [f"penalty={beta}"]) for beta in DEFAULT_BETAS}
    result = calibrate(development, DEFAULT_BETAS, at.__getitem__, args.waypoints)
    result["in_use"] = in_use
    if args.plot is not None:
        plot_calibration(result, args.plot)

    seeds = {task.name: (int(demos[0].seed), int(demos[-1].seed)) for task, demos in groups}
    first, last = min(s[0] for s in seeds.values()), max(s[1] for s in seeds.values())
    out = [
        f"**Cross-demo trajectory variability** (PELT, penalty {args.penalty}; demo seeds {first}-{last}; "
        "t = translation std, r = rotation std; — where a symmetry leaves it undefined):",
        "",
        *variability_table(spread),
        "",
        "**Interaction interval lengths** (same demos and segmenter):",
        "",
        *intervals_table(lengths),
        "",
        f"**Penalty calibration** on the last {args.calibration_demos} demos of each task "
        f"(cells: the task's score, and its mean interval): best beta **{result['best_value']}** "
        f"(paper: {PAPER_BETA} on RLBench-18; {in_use['from']} uses {in_use['value']}).",
        "",
        *calibration_table(result),
    ]
    text = "\n".join(out)
    print(text)
    if into_page:
        figure = ""
        if args.plot is not None:
            figure = f"\n\n![penalty calibration]({Path(os.path.relpath(args.plot, args.into.parent)).as_posix()})"
        write_script_section(args.into, args.section, [sys.argv[0], *(argv or sys.argv[1:])], text + figure)
    return 0


if __name__ == "__main__":
    sys.exit(main())
