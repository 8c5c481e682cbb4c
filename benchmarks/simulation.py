"""Simulator benchmark: per task, expert success over N seeds and seconds per demo; camera frame
time; physics steps per second.

    python benchmarks/simulation.py [--seeds 100] [--tasks stack-cube,peg-insertion] [--json]
        [--object-scale 1.2 | --object-scale 0.8,1.2]

`--object-scale` runs the experts under the object-scale perturbation: one factor, or a range
drawn per episode (each episode then rebuilds its scene, which the seconds per demo include).

Seconds per demo exclude the one-time shader warm-up (the first camera frame of the process),
which is measured and reported on its own.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=100)
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--tasks", default="", help="comma-separated; default: every task with an expert")
    parser.add_argument("--frames", type=int, default=10, help="camera frames to time")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--object-scale", default="1", help="a factor, or min,max drawn per episode")
    args = parser.parse_args()
    scale = [float(v) for v in args.object_scale.split(",")]

    from foci_core.plugins.registry import get_registry
    from foci_maniskill.config import ManiSkillConfig
    from foci_maniskill.simulator import ManiSkillSimulator

    registry = get_registry()
    names = [t for t in args.tasks.split(",") if t] or sorted(
        n for n, e in registry.tasks.items() if e.simulator == "maniskill"
    )
    sim = ManiSkillSimulator(ManiSkillConfig(perturbations={"object_scale": scale[0] if len(scale) == 1 else scale}))
    t0 = time.perf_counter()
    sim.reset(registry.task(names[0]).spec, 0)
    warmup = time.perf_counter() - t0

    frame_times = []
    for _ in range(args.frames):
        t = time.perf_counter()
        sim.observe()
        frame_times.append(time.perf_counter() - t)
    hold = sim.commanded_qpos()
    import numpy as np

    from foci_core.types import JointTrajectory

    steps = 200
    t = time.perf_counter()
    sim.execute(JointTrajectory(np.repeat(hold[None], steps, 0), np.zeros(steps, bool), sim.dt))
    steps_per_s = steps / (time.perf_counter() - t)

    rows = []
    for name in names:
        spec = registry.task(name).spec
        seconds, ok, failures = [], 0, []
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            t = time.perf_counter()
            demo = sim.expert_demo(spec, seed)
            seconds.append(time.perf_counter() - t)
            ok += int(demo.success)
            if not demo.success:
                failures.append(seed)
            if not args.json:
                print(
                    f"{name} seed {seed}: {'ok' if demo.success else 'FAIL'} {seconds[-1]:.2f}s",
                    file=sys.stderr,
                    flush=True,
                )
        rows.append(
            {
                "task": name,
                "seeds": args.seeds,
                "successes": ok,
                "success_rate": ok / args.seeds,
                "failed_seeds": failures,
                "median_s_per_demo": statistics.median(seconds),
                "max_s_per_demo": max(seconds),
            }
        )
    sim.close()
    result = {
        "object_scale": scale,
        "warmup_s": warmup,
        "camera": {
            "width": sim.config.camera.width,
            "height": sim.config.camera.height,
            "median_frame_s": statistics.median(frame_times),
        },
        "sim_steps_per_s": steps_per_s,
        "tasks": rows,
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return
    print(f"warm-up (first frame, shaders): {warmup:.1f} s")
    print(
        f"camera {result['camera']['width']}x{result['camera']['height']}: "
        f"{result['camera']['median_frame_s'] * 1000:.0f} ms per frame (median)"
    )
    print(f"control steps per second (holding still): {steps_per_s:.0f}")
    print(f"{'task':16} {'success':>10} {'s/demo':>8} {'max s':>7}  failed seeds")
    for r in rows:
        print(
            f"{r['task']:16} {r['successes']:>4}/{r['seeds']:<5} {r['median_s_per_demo']:8.2f} "
            f"{r['max_s_per_demo']:7.2f}  {r['failed_seeds']}"
        )


if __name__ == "__main__":
    main()
