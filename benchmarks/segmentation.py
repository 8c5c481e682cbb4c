"""Segmentation speed, and agreement of the fast backends with ruptures' Python Pelt.

Goal: segmenting one 300-step demo (all its subtasks: signals + change points) in under 50 ms.
Times are medians over `--repeats` runs after one warm-up, per backend ("exact" is the default).
Agreement: over many synthetic demos (and a real demo file, with --demos) and penalties
0.1..1.0, how many subtask windows get change points identical to ruptures' Pelt, for "exact"
(jump 1 and 5) and for ruptures' KernelCPD (jump 1); where KernelCPD differs, the gap between
its objective and Pelt's is listed (positive: Pelt's segmentation is better).

    python benchmarks/segmentation.py [--repeats 15] [--demos FILE] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np


def _time(fn, repeats: int) -> float:
    fn()  # warm-up: imports, first allocations
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--agreement-demos", type=int, default=20)
    parser.add_argument("--demos", type=Path, help="also check agreement on the demos of this file")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)

    from foci_segmentation.changepoints import detect_change_points
    from foci_segmentation.config import PeltConfig
    from foci_segmentation.segmenters import PeltSegmenter
    from foci_segmentation.signals import subtask_signals
    from foci_segmentation.subtasks import subtask_windows
    from foci_segmentation.synthetic import TASK, synthetic_demos

    demos, _ = synthetic_demos(5, seed=11, transport=(100, 110), interaction=(35, 40))
    demo = min(demos, key=lambda d: abs(d.length - 300))
    timings = {}
    for backend in ("exact", "kernelcpd", "pelt"):
        segmenter = PeltSegmenter(PeltConfig(backend=backend))
        timings[backend] = _time(lambda segmenter=segmenter: segmenter.segment(demo, TASK), args.repeats) * 1000.0

    groups = [("synthetic", TASK, synthetic_demos(args.agreement_demos, seed=12)[0])]
    if args.demos:
        from foci_core.data.inputs import group_by_task, read_demo_file

        groups += [(str(args.demos), t, ds) for t, ds in group_by_task(read_demo_file(args.demos))]
    import ruptures as rpt

    from foci_segmentation.changepoints import penalty_value

    def objective_gap(x, beta, a, b):
        cost = rpt.costs.CostRbf().fit(x)
        pen = penalty_value(beta, len(x), x.shape[1])

        def total(cps):
            pts = [0, *cps, len(x)]
            return sum(cost.error(s, e) for s, e in zip(pts, pts[1:])) + pen * (len(cps) + 1)

        return round(float(total(a) - total(b)), 6)

    agreement = []
    for label, task, ds in groups:
        total = same_exact = same_exact5 = same_kcpd = 0
        mismatches = []
        for d in ds:
            for w in subtask_windows(d, task):
                x = subtask_signals(d, task, w).stacked
                for beta in np.round(np.arange(0.1, 1.01, 0.1), 1):
                    beta = float(beta)
                    ref = detect_change_points(x, beta, backend="pelt")
                    total += 1
                    same_exact += detect_change_points(x, beta, backend="exact") == ref
                    same_exact5 += detect_change_points(x, beta, jump=5, backend="exact") == detect_change_points(
                        x, beta, jump=5, backend="pelt"
                    )
                    kcpd = detect_change_points(x, beta, backend="kernelcpd")
                    same_kcpd += kcpd == ref
                    if kcpd != ref and len(mismatches) < 8:
                        mismatches.append(
                            {
                                "seed": d.seed,
                                "subtask": w.index,
                                "beta": beta,
                                "kernelcpd": kcpd,
                                "pelt": ref,
                                "objective_gap": objective_gap(x, beta, kcpd, ref),
                            }
                        )
        agreement.append(
            {
                "demos": label,
                "task": task.name,
                "windows_x_betas": total,
                "exact_identical": same_exact,
                "exact_jump5_identical": same_exact5,
                "kernelcpd_identical": same_kcpd,
                "kernelcpd_mismatches": mismatches,
            }
        )
    result = {
        "demo_length": demo.length,
        "subtasks": len(TASK.subtasks),
        "repeats": args.repeats,
        "median_ms": {k: round(v, 3) for k, v in timings.items()},
        "goal_ms": 50.0,
        "meets_goal": timings["exact"] < 50.0,
        "agreement": agreement,
    }
    if args.json:
        json.dump(result, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print(f"one {demo.length}-step demo, {len(TASK.subtasks)} subtasks, median of {args.repeats}:")
        for k, v in timings.items():
            print(f"  {k:10s} {v:8.2f} ms")
        print(f"  goal < 50 ms with the default backend: {'met' if result['meets_goal'] else 'NOT met'}")
        for a in agreement:
            n = a["windows_x_betas"]
            print(
                f"{a['task']} ({a['demos']}), {n} windows x penalties: same change points as Pelt: "
                f"exact {a['exact_identical']}/{n}, exact jump 5 {a['exact_jump5_identical']}/{n}, "
                f"KernelCPD {a['kernelcpd_identical']}/{n}"
            )
            for m in a["kernelcpd_mismatches"]:
                print(f"  KernelCPD differs: {m}")
    return result


if __name__ == "__main__":
    main()
