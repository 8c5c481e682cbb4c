"""How far the estimated training labels are from the recorded ones, per demo and subtask.

    python benchmarks/demo_labels.py DEMO_FILE TASK [--params '{"robot_occludes": false}' ...]

With `policy.labels: estimated` (the default) a policy learns from the object poses that its
pose estimator sees at the demo's stored observations, carried with the gripper through grasps
(`foci_core.perception.tracking.demo_tracks`). This prints, for each estimator setting given (one
`--params` JSON each; none: the default), each demo's seed and each object-object subtask: the
error of the estimated source-in-target pose at the subtask's end (the label the goal head
learns) against the simulator's recorded poses, and of each object's own pose there, with the
target's symmetry folded. Then, per demo and object, each stored observation's estimate: its
error and its confidence, which decides which estimates a track keeps and how it weighs them.
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def _error(a, b) -> str:
    turn = (a.inv() @ b).rotation
    angle = np.degrees(np.arccos(np.clip((np.trace(turn) - 1) / 2, -1, 1)))
    return f"{1000 * np.linalg.norm(b.translation - a.translation):.2f} mm / {angle:.2f} deg"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("demo_file")
    parser.add_argument("task")
    parser.add_argument(
        "--params",
        action="append",
        default=None,
        help="JSON parameters of the registration estimator (repeat to compare)",
    )
    args = parser.parse_args()

    from foci_core.data.demofile import read_demos
    from foci_core.geometry.symmetry import fold_pose
    from foci_core.parts.privileged import LABELS, granted, privileged
    from foci_core.perception.tracking import demo_tracks
    from foci_core.plugins.registry import get_registry

    registry = get_registry()
    task = registry.task(args.task).spec
    demos = read_demos(args.demo_file)

    def folded(name, reference, pose):
        return fold_pose(pose, reference, task.symmetries.get(name))

    for params in args.params or ["{}"]:
        estimator = registry.build("pose_estimator", "registration", json.loads(params) or None)
        print(f"\n## registration {params}\n")
        print("| demo seed | subtask | label (source in target) | source | target |")
        print("|---|---|---|---|---|")
        for demo in demos:
            tracks = demo_tracks(demo, task, estimator, demo.meshes or None)
            with granted({LABELS}), privileged(LABELS):
                truth = {n: demo.object_poses[n] for n in demo.object_poses}
            for index, sub in enumerate(task.subtasks):
                if sub.source not in tracks or sub.target not in tracks:
                    continue  # the gripper's own pose is proprioception: no label error
                t = int(demo.subtask_ends[index])
                target = folded(sub.target, truth[sub.target][t], tracks[sub.target].poses[t])
                label = target.inv() @ tracks[sub.source].poses[t]
                print(
                    f"| {demo.seed} | {index} ({sub.source} -> {sub.target}) | "
                    f"{_error(truth[sub.target][t].inv() @ truth[sub.source][t], label)} | "
                    f"{_error(truth[sub.source][t], tracks[sub.source].poses[t])} | "
                    f"{_error(truth[sub.target][t], target)} |"
                )
        print("\n| demo seed | step | object | points | estimate | confidence |")
        print("|---|---|---|---|---|---|")
        for demo in demos:
            with granted({LABELS}), privileged(LABELS):
                truth = {n: demo.object_poses[n] for n in demo.object_poses}
            for step, obs in sorted(demo.observations.items()):
                for name in task.objects:
                    if name in task.markers or not len(obs.clouds.get(name, ())):
                        continue
                    est = estimator.estimate(obs, name, demo.meshes.get(name))
                    print(
                        f"| {demo.seed} | {step} | {name} | {len(obs.clouds[name])} | "
                        f"{_error(truth[name][step], folded(name, truth[name][step], est.pose))} | "
                        f"{est.confidence:.2f} |"
                    )


if __name__ == "__main__":
    main()
