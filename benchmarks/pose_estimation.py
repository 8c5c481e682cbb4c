"""Accuracy and speed of a pose estimator (default `registration`) against ground truth.

Per task object: median translation error (mm), median rotation error (deg) folded under the
task's declared symmetry and, beside it, under the symmetry the mesh actually has (detected from
its geometry: a peg whose head differs only in colour is symmetric to any geometric method) and
under the part of that symmetry that also keeps the mesh's vertex colours (what a colour-aware
estimator can still not tell apart: a peg's quarter turns about its long axis), the
share of gross failures (> 1 cm or > 10 deg, task symmetry), the scenes where the object was
too little seen to estimate (left out of the errors) and the median seconds per estimate.
Goals: at most 5 mm and 3 deg median on non-symmetric objects; under 0.5 s per object.

Scenes come from the front camera of the `maniskill` simulator (`--source rendered`: one reset
per seed, all task objects), or from ray-cast single views of the task objects' shapes
(`--source synthetic`: no simulator needed; camera as the simulator's default, 1 mm depth noise).
`--source auto` (default) renders when the simulator plugin is installed.

    python benchmarks/pose_estimation.py [--scenes 50] [--source auto] [--tasks a,b] [--json]
        [--params '{"use_color": false}']
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Iterator

import numpy as np

GOAL_MM, GOAL_DEG, GOAL_S = 5.0, 3.0, 0.5
DEFAULT_TASKS = "peg-insertion,plug-charger,pull-cube-tool,stack-cube,place-sphere"


def _rendered(
    task_names: list[str], scenes: int, camera: dict | None
) -> Iterator[tuple[str, str, str, object, object, object]]:
    """(task, object, declared symmetry, observation, mesh, true pose) from simulator resets."""
    from foci_core.plugins.registry import get_registry

    registry = get_registry()
    simulator = registry.build("simulator", "maniskill", {"camera": camera} if camera else None)
    try:
        for task_name in task_names:
            task = registry.task(task_name).spec
            for seed in range(scenes):
                obs = simulator.reset(task, seed)
                for name in task.objects:
                    if name in task.markers:  # drawn on the table, no body: nothing to register
                        continue
                    yield (
                        task_name,
                        name,
                        task.symmetries.get(name, "none"),
                        obs,
                        simulator.object_mesh(name),
                        obs.object_poses[name],
                    )
    finally:
        simulator.close()


def _synthetic(scenes: int) -> Iterator[tuple[str, str, str, object, object, object]]:
    from foci_perception.synthetic import SHAPES, look_at_camera, random_resting_pose, shape, synthetic_observation

    camera = look_at_camera([0.55, 0.0, 0.5], [-0.05, 0.0, 0.05], 160, 120, np.radians(55))
    rng = np.random.default_rng(0)
    for name in SHAPES:
        obj = shape(name)
        for _ in range(scenes):
            pose = random_resting_pose(obj, rng)
            yield (
                "synthetic",
                name,
                obj.symmetry,
                synthetic_observation({name: (obj.mesh, pose)}, camera, 0.001, rng),
                obj.mesh,
                pose,
            )


def _color_symmetry(mesh, geometric: str):
    """The rotations of the named discrete `geometric` group that also map the mesh's vertex
    colours onto the same colours (checked at the vertices), as a Symmetry; the name itself when
    the mesh has no colours or the group is continuous."""
    from scipy.spatial import cKDTree

    from foci_core.geometry.symmetry import SYMMETRIES, Symmetry
    from foci_perception.registration.colour import classify_colors, color_palette

    group = SYMMETRIES.get(geometric)
    palette = color_palette(mesh.vertex_colors)
    if group is None or group.is_continuous or palette is None:
        return geometric
    vertices = np.asarray(mesh.vertices, float)
    labels = classify_colors(mesh.vertex_colors, palette)
    tree = cKDTree(vertices)
    kept = [g for g in group.rotations if np.all(labels[tree.query(vertices @ g.T, k=1)[1]] == labels)]
    return Symmetry(f"{geometric}+colour", np.stack(kept))


def _simulator_available() -> bool:
    from foci_core.plugins.registry import get_registry

    return "maniskill" in get_registry().plugins["simulator"]


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=50, help="scenes (seeds) per task or shape")
    parser.add_argument("--source", choices=["auto", "rendered", "synthetic"], default="auto")
    parser.add_argument("--tasks", default=DEFAULT_TASKS, help="comma-separated tasks (rendered scenes)")
    parser.add_argument("--estimator", default="registration", help="pose estimator to compare with gt")
    parser.add_argument(
        "--params", default="{}", help="JSON parameters of the estimator, e.g. '{\"use_color\": false}'"
    )
    parser.add_argument(
        "--camera", default=None, metavar="WxH", help="render at this resolution instead of the simulator's default"
    )
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)

    from foci_core.geometry.symmetry import pose_error
    from foci_core.parts.privileged import grant_part
    from foci_core.plugins.registry import get_registry
    from foci_perception.symmetry_detect import detect_symmetry

    source = args.source
    if source == "auto":
        source = "rendered" if _simulator_available() else "synthetic"
        if source == "synthetic":
            print("note: the maniskill simulator is not installed; using synthetic views", file=sys.stderr)
    camera = None
    if args.camera:
        width, height = (int(v) for v in args.camera.lower().split("x"))
        camera = {"width": width, "height": height}
    scenes = _rendered(args.tasks.split(","), args.scenes, camera) if source == "rendered" else _synthetic(args.scenes)
    estimator = get_registry().build("pose_estimator", args.estimator, json.loads(args.params) or None)
    grant_part(estimator)  # a `gt` or `noisy` upper bound reads what it declares, as in a recipe

    rows: dict[tuple[str, str], dict] = {}
    geometric: dict[int, str] = {}
    colored: dict[int, object] = {}
    for task, name, declared, obs, mesh, truth in scenes:
        key = id(mesh) if source == "synthetic" else hash(np.asarray(mesh.vertices).round(5).tobytes())
        if key not in geometric:
            # A declared symmetry (a sphere's, a cylinder's) is never smaller than what the
            # axis-aligned detection can find.
            geometric[key] = declared if declared != "none" else detect_symmetry(mesh)
            colored[key] = _color_symmetry(mesh, geometric[key])
        row = rows.setdefault(
            (task, name),
            {
                "task": task,
                "object": name,
                "symmetry": declared,
                "geometric_symmetry": geometric[key],
                "trans_mm": [],
                "rot_deg": [],
                "rot_geometric_deg": [],
                "rot_color_deg": [],
                "seconds": [],
                "confidence": [],
                "unseen": 0,
                "points": [],
            },
        )
        if geometric[key] != row["geometric_symmetry"]:
            row["geometric_symmetry"] += "/" + geometric[key]  # sizes vary between seeds
        start = time.perf_counter()
        est = estimator.estimate(obs, name, mesh)
        row["seconds"].append(time.perf_counter() - start)
        row["points"].append(len(obs.clouds.get(name, ())))
        if "failure" in est.info:  # too few points seen: no estimate, counted apart
            row["unseen"] += 1
            continue
        t, r = pose_error(est.pose, truth, declared)
        _, rg = pose_error(est.pose, truth, geometric[key].split("/")[-1])
        _, rc = pose_error(est.pose, truth, colored[key])
        row["trans_mm"].append(float(t) * 1000)
        row["rot_deg"].append(float(np.degrees(r)))
        row["rot_geometric_deg"].append(float(np.degrees(rg)))
        row["rot_color_deg"].append(float(np.degrees(rc)))
        row["confidence"].append(est.confidence)

    results = []
    for row in rows.values():
        trans, rot = np.array(row["trans_mm"]), np.array(row["rot_deg"])
        if len(trans) == 0:
            trans = rot = np.array([np.nan])
        summary = {
            "task": row["task"],
            "object": row["object"],
            "symmetry": row["symmetry"],
            "geometric_symmetry": row["geometric_symmetry"],
            "scenes": len(row["seconds"]),
            "unseen": row["unseen"],
            "median_points": float(np.median(row["points"])),
            "median_trans_mm": float(np.median(trans)),
            "median_rot_deg": float(np.median(rot)),
            "median_rot_geometric_deg": float(np.median(row["rot_geometric_deg"] or [np.nan])),
            "median_rot_color_deg": float(np.median(row["rot_color_deg"] or [np.nan])),
            # share of estimates more than 90 deg off beyond what the colours leave symmetric
            "flipped": float(np.mean(np.array(row["rot_color_deg"] or [np.nan]) > 90)),
            "gross_failures": float(np.mean((trans > 10) | (rot > 10))),
            "median_seconds": statistics.median(row["seconds"]),
            "median_confidence": float(np.median(row["confidence"])),
        }
        checked = row["symmetry"] == "none"
        summary["goal_met"] = summary["median_seconds"] < GOAL_S and (
            not checked or (summary["median_trans_mm"] <= GOAL_MM and summary["median_rot_deg"] <= GOAL_DEG)
        )
        results.append(summary)
    report = {
        "source": source,
        "estimator": args.estimator,
        "params": json.loads(args.params),
        "scenes": args.scenes,
        "goals": {"median_trans_mm": GOAL_MM, "median_rot_deg": GOAL_DEG, "seconds": GOAL_S},
        "objects": results,
    }
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        from foci_core.cli import print_table

        print_table(
            f"{args.estimator} vs gt, {source} scenes",
            [
                "task",
                "object",
                "sym (task/geom)",
                "n",
                "unseen",
                "pts",
                "trans mm",
                "rot deg",
                "rot deg geom",
                "rot deg geom+col",
                "flipped",
                "gross",
                "s/est",
                "goal",
            ],
            [
                [
                    r["task"],
                    r["object"],
                    f"{r['symmetry']}/{r['geometric_symmetry']}",
                    r["scenes"],
                    r["unseen"],
                    int(r["median_points"]),
                    f"{r['median_trans_mm']:.2f}",
                    f"{r['median_rot_deg']:.2f}",
                    f"{r['median_rot_geometric_deg']:.2f}",
                    f"{r['median_rot_color_deg']:.2f}",
                    f"{r['flipped']:.0%}",
                    f"{r['gross_failures']:.0%}",
                    f"{r['median_seconds']:.3f}",
                    "yes" if r["goal_met"] else "NO",
                ]
                for r in results
            ],
        )
    return report


if __name__ == "__main__":
    main()
