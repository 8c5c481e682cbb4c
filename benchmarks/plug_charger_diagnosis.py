"""Where a plug-charger episode ends: the charger in the receptacle's goal frame.

    python benchmarks/plug_charger_diagnosis.py RUN_FOLDER [--seeds 10001,10002] [--set KEY=VALUE ...]

Runs the run folder's plug-charger checkpoint on the given seeds with its recipe, changed by
`--set` (e.g. `--set policy.execution.tracking=compliant`), and prints one table row per episode
from the simulator's true state, read here for diagnosis only, after the policy has finished:
the charger's position in ManiSkill's goal frame (x along the slots, in: 0 is home, minus the
pins' length is their tips at the receptacle's face; y across; z up), its rotation off the goal,
and what the compliant tracker recorded (searches, where it stopped, peak force).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def _matrix(pose) -> np.ndarray:
    """A ManiSkill pose (batch of one) as a 4x4 matrix."""
    from foci_core.geometry.se3 import Pose

    raw = pose.raw_pose[0].cpu().numpy().astype(float)
    return Pose.from_pos_quat(raw[:3], raw[3:], "wxyz").matrix


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--seeds", default="10001,10002,10003,10004")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()

    from foci_core.running.replay_runs import open_run

    run = open_run(args.run, args.overrides)
    print(
        "| seed | success | failure | charger in goal frame x, y, z (mm) | rotation off goal (deg) "
        "| searches | stopped short (mm) | peak force (N) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    try:
        for seed in (int(s) for s in args.seeds.split(",")):
            result = run.play("plug-charger", seed)
            env = run.truth().env.unwrapped  # how the episode ended, read after it
            rel = np.linalg.inv(_matrix(env.goal_pose)) @ _matrix(env.charger.pose)
            angle = np.degrees(np.arccos(np.clip((np.trace(rel[:3, :3]) - 1) / 2, -1, 1)))
            stretch = next(iter(result.info.get("compliance", {}).values()), {})
            left = stretch.get("left_m")
            failure = result.failure.value if result.failure is not None else "-"
            print(
                f"| {seed} | {result.success} | {failure} | {', '.join(f'{v:+.2f}' for v in rel[:3, 3] * 1000)} "
                f"| {angle:.2f} | {stretch.get('searches', '-')} | {'-' if left is None else f'{left * 1000:.1f}'} "
                f"| {stretch.get('peak_force', '-')} |",
                flush=True,
            )
    finally:
        run.close()


if __name__ == "__main__":
    main()
