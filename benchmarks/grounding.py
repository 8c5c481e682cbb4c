"""How well a grounding (default `model-search`) finds each task object in rendered scenes.

Per task object over `--scenes` resets per task (the suite's evaluation seeds, 10000 on): the
median and 10th percentile of the intersection-over-union of the points the grounding found
against the renderer's segmentation (the privileged ground truth, read here for scoring only),
the share of scenes where it found nothing, and the median translation / rotation error (task
symmetry) that the `registration` estimator reaches on the found points (`--no-pose` skips it);
per task the median and 90th percentile seconds per observation (wall clock, and the median CPU
seconds of the process: on a shared machine the wall clock counts other programs' turns) (the robot's model and the
objects' models prepared once beforehand, as a robot does at start-up), and the share of the
robot's points the self-filter took. Goals: median IoU >= 0.9 for every object not in the
gripper; grounding <= 0.3 s per observation.

    python benchmarks/grounding.py [--scenes 100] [--tasks a,b] [--grounding model-search]
        [--params '{"cluster_cell": 0.012}'] [--perturbations '{"distractors": 3}']
        [--camera '{"depth_noise_std": 0.002}'] [--no-pose]
        [--workers 3] [--json] [--save FILE]
        [--into docs/results/perception.md --section TITLE]
    python benchmarks/grounding.py --tables-from FILE [--into ... --section ...]  (a saved run's tables)
"""

from __future__ import annotations

import argparse
import json
import shlex
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from foci_core.results.pages import add_section_options, section_wanted, write_script_section

GOAL_IOU, GOAL_S = 0.9, 0.3
GROSS_MM, GROSS_DEG = 10.0, 10.0  # a registration this far off is a failure, not an inaccuracy
FOUND_IOU = 0.8  # an object counts as found in a scene with at least this IoU (the tests' bar)
FIRST_SEED = 10_000  # the suite's evaluation seeds (recipes/suite.yaml)
ALL_TASKS = (
    "peg-insertion,plug-charger,stack-cube,place-sphere,pull-cube-tool,poke-cube,stack-pyramid,open-drawer,turn-tap"
)


def _truth(frame):
    """(object -> point indices, robot's indices) of the frame, from the render ids."""
    from foci_core.parts.privileged import GT_MASKS, granted, privileged

    with granted({GT_MASKS}), privileged(GT_MASKS):
        objects, robot, _ = frame.segmentation.read()
    return objects, robot


def _indices(frame_tree, cloud: np.ndarray) -> np.ndarray:
    """Rows of the frame's points that a found cloud holds (carried points, not in the frame, drop out)."""
    if not len(cloud):
        return np.zeros(0, np.int64)
    distance, index = frame_tree.query(cloud, k=1)
    return np.unique(index[distance < 1e-9])


def _iou(found: np.ndarray, truth: np.ndarray) -> float:
    union = len(np.union1d(found, truth))
    return len(np.intersect1d(found, truth)) / union if union else 1.0


def measure(
    task_names: list[str],
    scenes: int,
    grounding_name: str,
    params: dict,
    pose: bool,
    perturbations: dict | None = None,
    camera: dict | None = None,
) -> dict:
    from dataclasses import replace

    from scipy.spatial import cKDTree

    from foci_core.geometry.symmetry import pose_error
    from foci_core.plugins.registry import get_registry
    from foci_core.types import RobotState

    registry = get_registry()
    settings = {k: v for k, v in (("perturbations", perturbations), ("camera", camera)) if v}
    simulator = registry.build("simulator", "maniskill", settings or None)
    grounding = registry.build("grounding", grounding_name, params or None)
    estimator = registry.build("pose_estimator", "registration") if pose else None
    rows: dict[tuple[str, str], dict] = {}
    tasks: dict[str, dict] = {}
    try:
        for task_name in task_names:
            task = registry.task(task_name).spec
            timing = tasks.setdefault(
                task_name, {"task": task_name, "seconds": [], "cpu_seconds": [], "robot_recall": []}
            )
            for seed in range(FIRST_SEED, FIRST_SEED + scenes):
                obs = simulator.reset(task, seed)
                frame = obs.frame
                if frame is None:
                    raise SystemExit("the simulator gives no camera frame (Observation.frame)")
                robot = RobotState(
                    obs.qpos,
                    obs.tcp_pose,
                    obs.gripper_closed,
                    simulator.robot_description(),
                    simulator.robot_base_pose(),
                    gripper_width=obs.gripper_width,
                )
                models = {n: None if n in task.markers else simulator.object_mesh(n) for n in task.objects}
                if not timing["seconds"]:  # set-up, as a robot does at start: its model, the object models
                    grounding.begin_episode(seed)
                    grounding.ground(frame, robot, task, models)
                grounding.begin_episode(seed)
                started, cpu = time.perf_counter(), time.process_time()
                found = grounding.ground(frame, robot, task, models)
                timing["seconds"].append(time.perf_counter() - started)
                timing["cpu_seconds"].append(time.process_time() - cpu)
                truth, robot_truth = _truth(frame)
                # the found clouds are rows of the frame the grounding read (model-search filters noisy depth)
                tree = cKDTree(getattr(grounding, "seen", lambda f: f)(frame).points)
                if robot_truth is not None and len(robot_truth) and found.robot_cloud is not None:
                    taken = _indices(tree, found.robot_cloud)
                    timing["robot_recall"].append(len(np.intersect1d(taken, robot_truth)) / len(robot_truth))
                grounded = replace(
                    obs,
                    clouds=found.clouds,
                    colors=found.colors,
                    robot_cloud=found.robot_cloud,
                    scene_cloud=found.scene_cloud,
                )
                for name in task.objects:
                    row = rows.setdefault(
                        (task_name, name),
                        {"task": task_name, "object": name, "iou": [], "missed": 0, "trans_mm": [], "rot_deg": []},
                    )
                    index = _indices(tree, found.clouds.get(name, np.zeros((0, 3))))
                    row["iou"].append(_iou(index, truth.get(name, np.zeros(0, np.int64))))
                    if not len(index):
                        row["missed"] += 1
                        continue
                    if estimator is None or name in task.markers:
                        continue
                    estimate = estimator.estimate(grounded, name, models[name])
                    if "failure" in estimate.info:
                        continue
                    t, r = pose_error(estimate.pose, obs.object_poses[name], task.symmetries.get(name, "none"))
                    row["trans_mm"].append(1000.0 * float(np.asarray(t).reshape(-1)[0]))
                    row["rot_deg"].append(float(np.degrees(np.asarray(r).reshape(-1)[0])))
            print(f"{task_name}: {scenes} scenes measured", file=sys.stderr, flush=True)  # progress of long runs
    finally:
        simulator.close()
    return {
        "scenes": scenes,
        "grounding": grounding_name,
        "params": params,
        "first_seed": FIRST_SEED,
        "perturbations": perturbations or {},
        "camera": camera or {},
        "objects": list(rows.values()),
        "tasks": list(tasks.values()),
    }


def _median(values: list[float]) -> float | None:
    return statistics.median(values) if values else None


def _cell(value: float | None, digits: int) -> str:
    return "—" if value is None else f"{value:.{digits}f}"


def _degrees(result: dict, row: dict) -> list[float]:
    """A row's rotation errors in degrees: files saved before `rot_units` was kept hold radians
    under `rot_deg` (pose_error's unit, which they did not convert)."""
    values = row["rot_deg"]
    return values if result.get("rot_units") == "deg" else [float(np.degrees(v)) for v in values]


def tables(result: dict) -> str:
    lines = [
        f"| task | object | median IoU | 10th pct IoU | scenes IoU >= {FOUND_IOU} | scenes missed | median t (mm) "
        f"| median r (deg) | pose off > {GROSS_MM:.0f} mm or {GROSS_DEG:.0f} deg |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in result["objects"]:
        iou = row["iou"]
        mark = "" if not iou or statistics.median(iou) >= GOAL_IOU else " (below goal)"
        degrees = _degrees(result, row)
        gross = sum(t > GROSS_MM or r > GROSS_DEG for t, r in zip(row["trans_mm"], degrees))
        lines.append(
            f"| {row['task']} | {row['object']} | {_cell(_median(iou), 3)}{mark} | "
            f"{_cell(float(np.percentile(iou, 10)) if iou else None, 3)} | "
            f"{sum(x >= FOUND_IOU for x in iou)}/{len(iou)} | {row['missed']}/{len(iou)} | "
            f"{_cell(_median(row['trans_mm']), 1)} | {_cell(_median(degrees), 2)} | "
            f"{f'{gross}/{len(degrees)}' if degrees else '—'} |"
        )
    lines += [
        "",
        "| task | median s / observation | 90th pct s | median CPU s | robot points taken (median) |",
        "|---|---|---|---|---|",
    ]
    for task in result["tasks"]:
        s = task["seconds"]
        lines.append(
            f"| {task['task']} | {_cell(_median(s), 3)} | "
            f"{_cell(float(np.percentile(s, 90)) if s else None, 3)} | {_cell(_median(task['cpu_seconds']), 3)} | "
            f"{_cell(_median(task['robot_recall']), 4)} |"
        )
    every = [x for task in result["tasks"] for x in task["seconds"]]
    cpu = [x for task in result["tasks"] for x in task["cpu_seconds"]]
    lines.append(
        f"| **all** | **{_cell(_median(every), 3)}** | "
        f"{_cell(float(np.percentile(every, 90)) if every else None, 3)} | {_cell(_median(cpu), 3)} | |"
    )
    return "\n".join(lines)


def _commit() -> str:
    """The checkout's commit, marked where the tree differs from it."""
    import subprocess

    root = Path(__file__).resolve().parent.parent
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True)
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"], cwd=root, capture_output=True, text=True
        )
    except OSError:
        return "unknown"
    return head.stdout.strip() + (" (with uncommitted changes)" if dirty.stdout.strip() else "") or "unknown"


def _measure(args) -> dict:
    """The measurement the command line asks for, the tasks spread over `--workers` processes."""
    names, params = args.tasks.split(","), json.loads(args.params)
    perturbations, camera = json.loads(args.perturbations), json.loads(args.camera)
    if args.workers <= 1:
        return measure(names, args.scenes, args.grounding, params, not args.no_pose, perturbations, camera)
    import multiprocessing

    shares = [names[i :: args.workers] for i in range(min(args.workers, len(names)))]
    with multiprocessing.get_context("spawn").Pool(len(shares)) as pool:
        parts = pool.starmap(
            measure,
            [(share, args.scenes, args.grounding, params, not args.no_pose, perturbations, camera) for share in shares],
        )
    order = {name: i for i, name in enumerate(names)}
    return {
        **parts[0],
        "objects": sorted((r for p in parts for r in p["objects"]), key=lambda r: order[r["task"]]),
        "tasks": sorted((t for p in parts for t in p["tasks"]), key=lambda t: order[t["task"]]),
    }


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=100, help="rendered scenes (seeds) per task")
    parser.add_argument("--tasks", default=ALL_TASKS, help="comma-separated tasks")
    parser.add_argument("--grounding", default="model-search", help="the grounding to measure")
    parser.add_argument("--params", default="{}", help="JSON parameters of the grounding")
    parser.add_argument("--no-pose", action="store_true", help="skip the registration on the found points")
    parser.add_argument(
        "--perturbations",
        default="{}",
        help='JSON simulator.perturbations, e.g. \'{"distractors": 3, "lighting": true}\'',
    )
    parser.add_argument(
        "--camera", default="{}", help="JSON simulator.camera settings, e.g. '{\"depth_noise_std\": 0.002}'"
    )
    parser.add_argument("--workers", type=int, default=1, help="processes the tasks are spread over")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--save", type=Path, help="also write the per-scene figures (JSON) to this file")
    parser.add_argument(
        "--tables-from", type=Path, help="measure nothing: the tables of the per-scene figures a --save wrote"
    )
    add_section_options(parser, "the tables")
    args = parser.parse_args(argv)
    into_page = section_wanted(parser, args)
    commit = _commit()  # at the start: the code the run imported, whatever changes while it runs
    if args.tables_from:
        result = json.loads(args.tables_from.read_text(encoding="utf-8"))
    else:
        result = _measure(args)
        result["commit"], result["argv"], result["rot_units"] = (
            commit,
            ["benchmarks/grounding.py", *sys.argv[1:]],
            "deg",
        )
    body = tables(result)
    if args.save:
        args.save.write_text(json.dumps(result, indent=1), encoding="utf-8")
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        print(body)
    if into_page:
        perturbations, camera = result.get("perturbations") or {}, result.get("camera") or {}
        measured = result.get("argv")
        source = (
            f"The tables of the per-scene figures in `{args.tables_from}`, measured by `python "
            f"{shlex.join(measured) if measured else 'benchmarks/grounding.py'}`.\n\n"
            if args.tables_from
            else ""
        )
        write_script_section(
            args.into,
            args.section,
            ["benchmarks/grounding.py", *(argv or sys.argv[1:])],
            f"{source}Measured at commit {result['commit']}. {result['scenes']} scenes per task, seeds "
            f"{result['first_seed']} on, grounding `{result['grounding']}`, perturbations "
            f"{json.dumps(perturbations) if perturbations else 'none'}"
            f"{f', camera {json.dumps(camera)}' if camera else ''}.\n\n{body}",
        )
    return result


if __name__ == "__main__":
    main()
