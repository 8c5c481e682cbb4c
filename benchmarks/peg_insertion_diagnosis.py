"""Where a peg-insertion episode ends: the peg's head relative to the hole, and the peg in the hand.

    python benchmarks/peg_insertion_diagnosis.py RUN_FOLDER [--gt] [--seeds 10000,10002]

Runs the run folder's peg-insertion checkpoint on the given seeds (its recipe's estimator, or gt
poses with --gt) and prints, per episode, one table row from the simulator's true state (read
here for diagnosis only, after the policy has finished): the head in ManiSkill's hole frame (the
success check wants x >= -0.015 m and y, z within the hole's radius), the peg's axis against the
hole's, how far the TCP ended from the last predicted TCP, and the head's distance from the TCP
(at the grasp it is the peg's half length plus the expert's grasp offset, 6 cm behind the middle; less means the
peg slid back through the fingers).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--gt", action="store_true", help="ground-truth poses instead of the recipe's estimator")
    parser.add_argument("--seeds", default="10000,10001,10002,10003")
    args = parser.parse_args()

    from foci_core.running.replay_runs import open_run

    run = open_run(args.run, replace_parts={"pose_estimator": "gt"} if args.gt else None)
    print(
        "| seed | success | failure | peg half length (m) | head in hole frame (m) | hole radius (m) "
        "| peg axis vs hole axis (deg) | TCP to last predicted (mm) | head to TCP (m) |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    try:
        for seed in (int(s) for s in args.seeds.split(",")):
            result = run.play("peg-insertion", seed)
            sim = run.truth()  # how the episode ended, read after it
            env = sim.env
            _, head = env.has_peg_inserted()
            poses = sim.object_poses()  # functional frames: the box's hole, the peg's head
            axis = (poses["box"].inv() @ poses["peg"]).rotation[0, 0]
            predicted = np.array(result.info["predicted_tcp"][-1][-1]) if result.info.get("predicted_tcp") else None
            gap = "-" if predicted is None else f"{np.linalg.norm(predicted - sim.tcp_pose().translation) * 1000:.1f}"
            in_hand = np.linalg.norm((sim.tcp_pose().inv() @ poses["peg"]).translation)
            failure = result.failure.value if result.failure is not None else "-"
            print(
                f"| {seed} | {result.success} | {failure} | {float(env.peg_half_sizes[0, 0]):.4f} "
                f"| {', '.join(f'{v:+.4f}' for v in head[0].numpy())} | {float(env.box_hole_radii[0]):.4f} "
                f"| {np.degrees(np.arccos(np.clip(axis, -1, 1))):.2f} | {gap} | {in_hand:.4f} |"
            )
    finally:
        run.close()


if __name__ == "__main__":
    main()
