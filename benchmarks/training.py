"""Benchmark of the interaction model: train one task from one demo (a GOI and an OOI model) with
the reference settings, then time single predictions and report peak memory.

    python benchmarks/training.py [--json] [--observations 8] [--threads 1] [--repeats 1] [--encoder pointnet2]

One demo gives one trajectory per subtask and several observations of it (views at different
time steps), so each model sees `--observations` samples sharing one label; with batch 8 and
150 epochs that is 150 optimiser steps per model. Goals (on this machine): GOI + OOI training
under 5 minutes, one prediction under 50 ms.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch

from foci_policies.model import synthetic
from foci_policies.model.inference import load
from foci_policies.model.training import train_interactions

TRAIN_GOAL_S = 300.0
PREDICT_GOAL_MS = 50.0


def one_demo(observations: int, seed: int) -> list:
    """The samples one demo of a stacking task gives: grasp the block, then place it."""
    goi = synthetic.grasp_from_above(1, observations, seed=seed, points=4096, task="bench-stack")
    ooi = synthetic.place_on_top(1, observations, seed=seed + 1, points=4096, task="bench-stack")
    return goi + ooi


def time_predictions(path: Path, sample, count: int, samples: int) -> dict:
    predictor = load(path)
    predictor.predict(sample.source_cloud, sample.target_cloud, sample.instruction, samples=samples)  # warm-up
    times = []
    for i in range(count):
        start = time.perf_counter()
        predictor.predict(sample.source_cloud, sample.target_cloud, sample.instruction, samples=samples, seed=i)
        times.append((time.perf_counter() - start) * 1000)
    return {"median_ms": round(statistics.median(times), 2), "max_ms": round(max(times), 2)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    parser.add_argument("--observations", type=int, default=8, help="samples per subtask from the demo")
    parser.add_argument("--epochs", type=int, default=150)
    # One thread: on a shared 2-core machine two OpenMP threads spin against other processes
    # (measured here: 29 s with 1 thread, 441 s with 2, under a load average of ~7).
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--repeats", type=int, default=1, help="training runs (median reported)")
    parser.add_argument("--predictions", type=int, default=30, help="timed predictions (median reported)")
    parser.add_argument("--text-encoder", default="minilm")
    parser.add_argument("--encoder", default="pointnet2", help="point-cloud encoder (pointnet2, masked-pointnet)")
    args = parser.parse_args(argv)

    samples = one_demo(args.observations, seed=0)
    model_cfg = {
        "text_encoder": {"name": args.text_encoder},  # everything else: the defaults
        "pointcloud_encoder": {"name": args.encoder},
    }
    train_cfg = {"epochs": args.epochs, "threads": args.threads, "seed": 0}
    runs = []
    with tempfile.TemporaryDirectory(prefix="foci-bench-") as tmp:
        for r in range(args.repeats):
            out = Path(tmp) / f"run{r}"
            start = time.perf_counter()
            paths = train_interactions(samples, model_cfg, train_cfg, out, resume=False, show_progress=not args.json)
            total = time.perf_counter() - start
            metrics = {k: json.loads((p.parent / "metrics.json").read_text()) for k, p in paths.items()}
            runs.append((total, metrics, paths))
        total_s = statistics.median(r[0] for r in runs)
        _, metrics, paths = runs[len(runs) // 2]
        torch.set_num_threads(args.threads)
        ooi_sample = next(s for s in samples if s.kind.value == "OOI")
        predict_1 = time_predictions(paths["OOI"], ooi_sample, args.predictions, samples=1)
        predict_5 = time_predictions(paths["OOI"], ooi_sample, args.predictions, samples=5)

    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux reports KiB
    result = {
        "machine": {"threads": args.threads, "torch": torch.__version__},
        "setup": {
            "observations_per_subtask": args.observations,
            "epochs": args.epochs,
            "text_encoder": args.text_encoder,
            "encoder": args.encoder,
            "repeats": args.repeats,
        },
        "train_seconds_goi_plus_ooi": round(total_s, 1),
        "train_goal_seconds": TRAIN_GOAL_S,
        "per_model": {
            k: {
                key: m[key]
                for key in ("steps", "seconds", "final_loss", "goal_translation_error_m", "goal_rotation_error_deg")
            }
            for k, m in metrics.items()
        },
        "predict_ms_1_sample": predict_1,
        "predict_ms_5_samples": predict_5,
        "predict_goal_ms": PREDICT_GOAL_MS,
        "peak_rss_mb": round(peak_mb, 1),
        "meets_goals": bool(total_s < TRAIN_GOAL_S and predict_1["median_ms"] < PREDICT_GOAL_MS),
    }
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"train GOI+OOI: {result['train_seconds_goi_plus_ooi']} s (goal < {TRAIN_GOAL_S:.0f} s)")
        for kind, m in result["per_model"].items():
            print(
                f"  {kind}: {m['steps']} steps, {m['seconds']} s, final loss {m['final_loss']:.3f}, "
                f"goal error {m['goal_translation_error_m'] * 1000:.1f} mm / {m['goal_rotation_error_deg']:.2f} deg"
            )
        print(
            f"predict: {predict_1['median_ms']} ms (1 sample), {predict_5['median_ms']} ms (5 samples); "
            f"goal < {PREDICT_GOAL_MS:.0f} ms"
        )
        print(f"peak memory: {result['peak_rss_mb']} MB")
    return 0 if result["meets_goals"] else 1


if __name__ == "__main__":
    sys.exit(main())
