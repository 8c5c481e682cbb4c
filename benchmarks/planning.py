"""Planning benchmark: `fcl-rrt` on random reachable tabletop queries.

Each query is a random cluttered table (4 boxes up to 30 cm tall by default), a random collision-free start
configuration and
a random downward TCP goal that has a collision-free IK solution. Every returned trajectory is
re-checked by `foci_planning.verify.IndependentChecker` (Pinocchio + coal on the URDF's exact
meshes) every 0.005 rad. The `straight` baseline runs on the same queries for comparison.

    python benchmarks/planning.py [--queries 200] [--seed 0] [--json]

Goals (issue 5): success >= 99 %, median plan time < 0.5 s on a 2-core CPU, zero colliding paths.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np


def make_queries(n: int, seed: int, boxes: int = 4, max_height: float = 0.3):
    from foci_core.robot.kinematics import PandaKinematics, default_panda_paths
    from foci_planning.collision import CollisionChecker, RobotCollisionModel
    from foci_planning.scenes import ROBOT_BASE, random_clutter, random_tcp_goal

    rng = np.random.default_rng(seed)
    kin = PandaKinematics(base_pose=ROBOT_BASE)
    model = RobotCollisionModel(kin, default_panda_paths()["srdf"])
    queries = []
    while len(queries) < n:
        scene = random_clutter(rng, boxes, max_height)
        checker = CollisionChecker(model, scene)
        start = None
        for _ in range(200):  # a collision-free start with the TCP above the table
            q = kin.random_configuration(rng)
            if kin.fk(q).translation[2] > 0.05 and not checker.in_collision(q):
                start = q
                break
        if start is None:
            continue
        goal = random_tcp_goal(rng)
        sols = kin.ik_solutions(
            goal, start, count=1, restarts=20, rng=rng, accept=lambda q, checker=checker: not checker.in_collision(q)
        )
        if sols:
            queries.append((scene, start, goal))
    return kin, queries


def obstacle_study(kin, srdf, seed: int, runs: int = 10) -> dict:
    """The paper's obstacle-avoidance set-up: a 25 cm wall between source and target."""
    from foci_core.plugins.registry import get_registry
    from foci_planning.scenes import HOME_Q, ROBOT_BASE, obstacle_scene
    from foci_planning.verify import IndependentChecker

    study = obstacle_scene()
    start = kin.ik(study.start_tcp, HOME_Q)
    exact = IndependentChecker(kin, srdf, study.scene)
    out = {"runs": runs, "fcl_rrt_success": 0, "fcl_rrt_colliding": 0, "straight_colliding": 0}
    times = []
    for k in range(runs):
        for name in ("fcl-rrt", "straight"):
            planner = get_registry().build("planner", name, {"seed": seed + k})
            planner.setup({}, 0.05, ROBOT_BASE)
            t0 = time.perf_counter()
            result = planner.plan_to_pose(start, study.goal_tcp, study.scene)
            if name == "fcl-rrt":
                times.append(time.perf_counter() - t0)
            if not result.success:
                continue
            hit = bool(exact.path_contacts(result.trajectory.positions, 0.005))
            if name == "fcl-rrt":
                out["fcl_rrt_success"] += 1
                out["fcl_rrt_colliding"] += int(hit)
            else:
                out["straight_colliding"] += int(hit)
    out["fcl_rrt_median_s"] = float(np.median(times))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--queries", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--boxes", type=int, default=4, help="obstacle boxes per scene")
    ap.add_argument("--max-height", type=float, default=0.3, help="tallest box, m")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)

    from foci_core.plugins.registry import get_registry
    from foci_core.robot.kinematics import default_panda_paths
    from foci_planning.scenes import ROBOT_BASE
    from foci_planning.verify import IndependentChecker

    kin, queries = make_queries(args.queries, args.seed, args.boxes, args.max_height)
    srdf = default_panda_paths()["srdf"]
    reg = get_registry()
    report = {
        "queries": len(queries),
        "seed": args.seed,
        "boxes": args.boxes,
        "max_height_m": args.max_height,
        "planners": {},
    }
    for name in ("fcl-rrt", "straight"):
        planner = reg.build("planner", name, {"seed": args.seed})
        planner.setup({}, 0.05, ROBOT_BASE)
        times, cpu, ok, colliding, failures, goal_err, searched, durations = [], [], 0, 0, {}, [], 0, []
        for k, (scene, start, goal) in enumerate(queries):
            t0, c0 = time.perf_counter(), time.process_time()
            result = planner.plan_to_pose(start, goal, scene)
            times.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)  # this process's CPU: less sensitive to load
            if not result.success:
                failures[result.failure.value] = failures.get(result.failure.value, 0) + 1
                continue
            ok += 1
            searched += int(getattr(planner, "last_stats", {}).get("rrt_iterations", 0) > 0)
            path = result.trajectory.positions
            durations.append(len(path) * result.trajectory.dt)
            dp, da = kin.fk(path[-1]).distance(goal)
            goal_err.append((float(dp), float(da)))
            if IndependentChecker(kin, srdf, scene).path_contacts(path, 0.005):
                colliding += 1
            if not args.json and (k + 1) % 20 == 0:
                print(f"{name}: {k + 1}/{len(queries)}", file=sys.stderr)
        t = np.array(times)
        report["planners"][name] = {
            "success_rate": ok / max(len(queries), 1),
            "median_s": float(np.median(t)),
            "p95_s": float(np.percentile(t, 95)),
            "max_s": float(np.max(t)),
            "median_cpu_s": float(np.median(cpu)),
            "p95_cpu_s": float(np.percentile(cpu, 95)),
            "colliding_paths": colliding,
            "failures": failures,
            "needed_rrt_search": searched,
            "median_trajectory_s": float(np.median(durations)) if durations else 0.0,
            "max_trajectory_s": float(np.max(durations)) if durations else 0.0,
            "max_goal_error_m": max((e[0] for e in goal_err), default=0.0),
            "max_goal_error_rad": max((e[1] for e in goal_err), default=0.0),
        }
    report["obstacle_study"] = obstacle_study(kin, srdf, args.seed)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"{report['queries']} random tabletop queries (seed {args.seed})")
        for name, r in report["planners"].items():
            print(
                f"{name:9s} success {100 * r['success_rate']:.1f}%  median {r['median_s']:.3f} s  "
                f"p95 {r['p95_s']:.3f} s  (CPU median {r['median_cpu_s']:.3f} s)  colliding paths "
                f"{r['colliding_paths']}  "
                f"searched {r['needed_rrt_search']}  "
                f"trajectory median {r['median_trajectory_s']:.2f} s  "
                f"failures {r['failures']}"
            )
        o = report["obstacle_study"]
        print(
            f"obstacle study ({o['runs']} planner seeds): fcl-rrt success {o['fcl_rrt_success']}, "
            f"colliding {o['fcl_rrt_colliding']}, median {o['fcl_rrt_median_s']:.3f} s; "
            f"straight colliding {o['straight_colliding']}/{o['runs']}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
