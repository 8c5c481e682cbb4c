"""How close the peg-insertion expert's arm comes to the box, for a grasp offset and an insertion depth.

    python benchmarks/peg_clearance.py [--seeds 30] [--grasp-behind 0.04,0.06] [--head-past 0.02,0.0]

PegInsertionSide's box is as deep as the peg is long, so the hand holding the peg ends up near
the box's face. For each pair of settings (`GRASP_BEHIND`: how far behind the peg's middle the
expert grasps; `HEAD_PAST_CENTRE`: where it stops the head, from the hole's centre) this runs the
expert on seeds 0..N-1 and prints its success and the smallest separation SAPIEN reports between
the arm (links 5-7, the hand) and the box at the end: 0 means the arm is pressed on the box, and
a policy that plans collision-free cannot copy that demo.
"""

from __future__ import annotations

import argparse

ARM_LINKS = ("panda_link5", "panda_link6", "panda_link7", "panda_hand")


def arm_box_separation(env) -> tuple[float, str]:
    """The smallest separation (m) of any arm-box contact pair SAPIEN tracks, and the link."""
    nearest, link = float("inf"), ""
    for contact in env.scene.sub_scenes[0].get_contacts():
        names = [body.entity.name for body in contact.bodies]
        arm = [n for n in names if n in ARM_LINKS]
        if arm and any("box" in n for n in names) and contact.points:
            separation = min(p.separation for p in contact.points)
            if separation < nearest:
                nearest, link = separation, arm[0]
    return nearest, link


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=30)
    parser.add_argument("--grasp-behind", default="0.04,0.06")
    parser.add_argument("--head-past", default="0.02,0.0")
    args = parser.parse_args()

    import numpy as np

    import foci_maniskill.tasks.peg_insertion as peg_task
    from foci_core.plugins.registry import get_registry

    registry = get_registry()
    sim = registry.build("simulator", "maniskill")
    task = registry.task("peg-insertion").spec
    print(
        "| grasp behind middle (m) | head past hole centre (m) | success | arm-box separation min (m) "
        "| median (m) | seeds with the arm on the box |"
    )
    print("|---|---|---|---|---|---|")
    for behind in (float(x) for x in args.grasp_behind.split(",")):
        for past in (float(x) for x in args.head_past.split(",")):
            peg_task.GRASP_BEHIND, peg_task.HEAD_PAST_CENTRE = behind, past
            successes, separations = 0, []
            for seed in range(args.seeds):
                sim.expert_demo(task, seed)
                successes += bool(sim.success())
                separations.append(min(arm_box_separation(sim.env)[0], 1.0))
            on_box = sum(s < 1e-4 for s in separations)
            print(
                f"| {behind} | {past} | {successes}/{args.seeds} | {min(separations):.4f} "
                f"| {np.median(separations):.4f} | {on_box} |",
                flush=True,
            )
    sim.close()


if __name__ == "__main__":
    main()
