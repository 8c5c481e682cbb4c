"""Cross-embodiment: Panda-trained Foci checkpoints evaluated on the Panda and on ManiSkill's Fetch.

Per task one checkpoint is trained on Panda demos (`foci train`, registration poses), then
evaluated twice on the same seeds with `foci eval`: as trained, and with
`--set simulator.robot=fetch --set embodiment.type=fetch` (no retraining). Everything lands in
`ROOT/<task>/` (the run folder, `eval-panda/`, `eval-fetch/`); evaluations resume, and a
finished checkpoint is not trained again.

    python benchmarks/cross_embodiment.py run [--root runs/fetch] [--tasks stack-cube,...]
    python benchmarks/cross_embodiment.py table [--root runs/fetch]     # markdown, from the folders
    python benchmarks/cross_embodiment.py table --ablation runs/fetch-main [--fetch Fetch ...]
        [--into docs/results/cross-embodiment.md --section TITLE]   # an ablation's base (Panda) vs its Fetch variant
    python benchmarks/cross_embodiment.py reach [--torsos 0.2,0] [--tilts 20,-20]
        [--into docs/results/cross-embodiment.md --section TITLE]   # where each robot reaches a top-down grasp

The table is computed from the `results.jsonl` of the eval folders only: per robot the success
rate as mean +- standard deviation over the evaluation's runs, the Fetch's rate as a fraction of
the Panda's, the failures by kind, and how many of the Fetch's failures were a pose for which
the planner found no IK solution (beyond the arm's reach from where it stands).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path

from foci_core.results.pages import add_section_options, section_wanted, write_script_section
from foci_core.results.success import mean_and_spread, per_run_rates
from foci_core.running.episode_rows import read_rows

TASKS = ["stack-cube", "stack-pyramid", "place-sphere", "poke-cube", "pull-cube-tool"]
RECIPES = Path(__file__).resolve().parents[1] / "recipes"
# a small model that trains in about a minute on one CPU core; poses by registration
SETTINGS = ["pose_estimator.type=registration", "policy.width=64", "policy.num_points=512", "policy.training.steps=600"]
FETCH = ["simulator.robot=fetch", "embodiment.type=fetch"]


def _foci() -> str:
    return shutil.which("foci", path=str(Path(sys.executable).parent)) or "foci"


def _sets(values: list[str]) -> list[str]:
    return [a for v in values for a in ("--set", v)]


def commands(root: Path, task: str) -> list[list[str]]:
    recipe, run = str(RECIPES / f"{task}.yaml"), root / task
    return [
        [_foci(), "train", recipe, "--out", str(run), *_sets(SETTINGS)],
        [_foci(), "eval", recipe, "--checkpoint", str(run), "--out", str(run / "eval-panda"), *_sets(SETTINGS)],
        [_foci(), "eval", recipe, "--checkpoint", str(run), "--out", str(run / "eval-fetch"), *_sets(SETTINGS + FETCH)],
    ]


def run(root: Path, tasks: list[str]) -> None:
    for task in tasks:
        train, *evals = commands(root, task)
        # a finished checkpoint is kept as it is (a recipe key added since would refuse the resume)
        if not (root / task / "checkpoints" / task / "DONE").is_file():
            print("$", " ".join(train), flush=True)
            subprocess.run(train, check=True)
        for cmd in evals:
            print("$", " ".join(cmd), flush=True)
            subprocess.run(cmd, check=True)


def _rows(folder: Path) -> list[dict]:
    return [row for _, row in read_rows(folder / "results.jsonl")]


def _rate(rows: list[dict]) -> tuple[float, float]:
    """Success % as mean and spread over the runs, as every results table gives them."""
    mean, spread = mean_and_spread(per_run_rates(rows))
    return (100.0 * mean, 100.0 * spread) if mean is not None else (0.0, 0.0)


def _failures(rows: list[dict]) -> str:
    kinds = Counter(r["failure"] for r in rows if not r["success"])
    return ", ".join(f"{k}: {n}" for k, n in kinds.most_common()) or "none"


def _unfollowable(rows: list[dict]) -> str:
    """Failures in which, at some grasp, the policy's look-ahead found no way to take it from
    which all of the held object's next moves could be followed (`grasps_followed`: 1, or True
    in runs before partial pushes); '-' where no episode has a look-ahead (grasps as learned)."""
    looked = [r for r in rows if r.get("info", {}).get("grasps_followed")]
    if not looked:
        return "-"
    return str(
        sum(
            1
            for r in looked
            if not r["success"]
            and any(not any(m == 1 for ways in marks for m in ways) for marks in r["info"]["grasps_followed"].values())
        )
    )


def _cut_short(rows: list[dict]) -> str:
    """Episodes whose push the arm followed only part of the way (`push_followed_m`, runs with
    `execution.partial_push`), and how many of those the task's check passed."""
    cut = [r for r in rows if "push_followed_m" in r.get("info", {})]
    return f"{len(cut)} ({sum(1 for r in cut if r['success'])})"


def _task_rows(folder: Path, task: str) -> list[dict]:
    return [r for r in _rows(folder) if r.get("task") == task]


def folder_pairs(
    root: Path, tasks: list[str], ablation: bool, fetch_folders: list[str]
) -> dict[str, tuple[list, dict[str, list]]]:
    """Per task the Panda's episodes and, per Fetch variant, the Fetch's: from
    `ROOT/<task>/eval-panda|eval-fetch`, or, for an ablation (`foci ablate ... --eval-variant
    'Fetch: simulator.robot=fetch; embodiment.type=fetch'`), from its base folder and each Fetch
    variant's folder."""
    if ablation:
        return {t: (_task_rows(root / "base", t), {f: _task_rows(root / f, t) for f in fetch_folders}) for t in tasks}
    return {t: (_rows(root / t / "eval-panda"), {"Fetch": _rows(root / t / "eval-fetch")}) for t in tasks}


def table(pairs: dict[str, tuple[list, dict[str, list]]]) -> str:
    """One row per task and Fetch variant, on the seeds both robots played."""
    variants = sorted({v for _, fetches in pairs.values() for v in fetches}, key=lambda v: (len(v), v))
    several = len(variants) > 1
    head = "| task | " + ("Fetch variant | " if several else "")
    lines = [
        head + "episodes | Panda success % | Fetch success % | Fetch / Panda | Fetch failures | "
        "of them out of the Fetch's reach | of them a joint at its limit | "
        "of them with no grasp the look-ahead could follow | Fetch pushes cut short (succeeded) | "
        "Panda failures | Panda pushes cut short (succeeded) |",
        "|---|" + ("---|" if several else "") + "---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for task, (panda_all, fetches) in pairs.items():
        for variant in variants:
            fetch = fetches.get(variant, [])
            cell = f"| {task} | " + (f"{variant} | " if several else "")
            if not panda_all or not fetch:
                lines.append(cell + "(not evaluated yet) | | | | | | | | | | |")
                continue
            common = sorted({r["seed"] for r in panda_all} & {r["seed"] for r in fetch})
            panda = [r for r in panda_all if r["seed"] in common]
            fetch = [r for r in fetch if r["seed"] in common]
            (pm, ps), (fm, fs) = _rate(panda), _rate(fetch)
            ratio = f"{100.0 * fm / pm:.0f} %" if pm > 0 else "-"
            runs = len({r["run"] for r in fetch})
            # a pose no IK solution reaches (the planner's no_ik): beyond the arm's reach from its base
            unreachable = sum(1 for r in fetch if not r["success"] and "no_ik" in r.get("reason", ""))
            # the planner names a joint at its limit where a tracked path left the workspace
            at_limit = sum(1 for r in fetch if not r["success"] and "at its limit" in r.get("reason", ""))
            lines.append(
                cell + f"{len(common) // max(runs, 1)} x {runs} | {pm:.1f} ± {ps:.1f} | "
                f"{fm:.1f} ± {fs:.1f} | {ratio} | {_failures(fetch)} | {unreachable} | "
                f"{at_limit} | {_unfollowable(fetch)} | {_cut_short(fetch)} | {_failures(panda)} | "
                f"{_cut_short(panda)} |"
            )
    return "\n".join(lines)


def reach(heights=(0.02, 0.107), ys=(0.0, 0.1, 0.2), torsos=(), tilts=()) -> str:
    """Per robot, as placed by the simulator: the nearest and the furthest table x (m) at which a
    top-down canonical TCP (the skills' grasps) at each height has an IK solution, the ends of the
    stretch along x that holds the first x reached. `torsos`: more Fetch rows, its torso held at each of these
    heights (m) instead of its own; `tilts`: more Fetch rows, the grasp tipped about its closing
    axis by each of these angles (degrees, `embodiment.grasp_tilt_deg`)."""
    import dataclasses

    import numpy as np

    from foci_core.geometry.se3 import Pose
    from foci_core.plugins.registry import get_registry
    from foci_core.robot.descriptions import robot_description
    from foci_core.robot.kinematics import RobotKinematics
    from foci_maniskill.robots import ROBOTS

    down = np.diag([1.0, -1.0, -1.0])  # canonical x along the table's x: tipping moves the reach in x
    lines = [
        "| robot | " + " | ".join(f"z = {z:.3f}, y = {y:.1f}" for z in heights for y in ys) + " |",
        "|---|" + "---|" * (len(heights) * len(ys)),
    ]
    bases = {"panda": (-0.615, 0.0, 0.0), "fetch": ROBOTS["fetch"].base_position}  # panda: ManiSkill's
    rows = [("panda", "panda", None, 0.0), ("fetch, grasp as learned", "fetch", None, 0.0)]
    rows += [(f"fetch, torso at {t:g} m", "fetch", t, 0.0) for t in torsos]
    rows += [(f"fetch, grasp tipped {a:g} deg", "fetch", None, a) for a in tilts]
    for label, name, torso, tilt in rows:
        description = robot_description(name)
        if torso is not None:
            held = {**dict(description.joint_positions), "torso_lift_joint": torso}
            description = dataclasses.replace(description, joint_positions=tuple(sorted(held.items())))
        base = Pose.from_rt(None, bases[name])
        kin = RobotKinematics(description, base)
        gripper = get_registry().build("embodiment", name, {"grasp_tilt_deg": tilt} if name == "fetch" else {})
        seed = np.array(ROBOTS[name].ready) if ROBOTS[name].ready else 0.5 * (kin.lower + kin.upper)

        def reaches(x, y, z, gripper=gripper, base=base, kin=kin, seed=seed) -> bool:
            grasp = gripper.grasps(Pose.from_rt(down, [x, y, z]), base)[0]
            return kin.ik(gripper.to_robot(grasp), seed, restarts=30, rng=0) is not None

        cells = []
        for z in heights:
            for y in ys:
                inside = next((x for x in np.arange(-0.3, 0.31, 0.05) if reaches(x, y, z)), None)
                if inside is None:
                    cells.append("-")
                    continue
                ends = []
                for step in (-0.01, 0.01):  # out from a reached x in 1 cm steps, then bisect the last
                    lo = inside
                    while abs(lo + step) < 1.0 and reaches(lo + step, y, z):
                        lo += step
                    hi = lo + step
                    for _ in range(6):
                        mid = 0.5 * (lo + hi)
                        lo, hi = (mid, hi) if reaches(mid, y, z) else (lo, mid)
                    ends.append(lo)
                near = f"{ends[0]:.3f}" if ends[0] > -0.995 else "< -0.99"  # past the scan's end
                cells.append(f"{near} .. {ends[1]:.3f}")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", choices=["run", "table", "reach"])
    parser.add_argument("--root", type=Path, default=Path("runs/fetch"))
    parser.add_argument("--tasks", default=",".join(TASKS), help="comma-separated")
    parser.add_argument("--ablation", type=Path, help="table: an ablation folder instead of --root's layout")
    parser.add_argument(
        "--torsos", default="", help="reach: also the Fetch with its torso at these heights (m), comma-separated"
    )
    parser.add_argument(
        "--tilts",
        default="",
        help="reach: also the Fetch with its grasps tipped by these angles (degrees), comma-separated",
    )
    parser.add_argument(
        "--fetch", action="append", help="table: an ablation's Fetch variant folder (repeatable; default Fetch)"
    )
    add_section_options(parser, "the table (modes table and reach)")
    args = parser.parse_args()
    into_page = section_wanted(parser, args)
    tasks = [t for t in args.tasks.split(",") if t]
    if args.mode == "run":
        run(args.root, tasks)
        return
    if args.mode == "reach":
        text = reach(
            torsos=[float(t) for t in args.torsos.split(",") if t], tilts=[float(t) for t in args.tilts.split(",") if t]
        )
    else:
        root = args.ablation or args.root
        text = table(folder_pairs(root, tasks, args.ablation is not None, args.fetch or ["Fetch"]))
    print(text)
    if into_page:
        write_script_section(args.into, args.section, sys.argv, text)


if __name__ == "__main__":
    main()
