"""A perfect model: the Foci policy with gt poses executing the demo's own interaction segments.

    python benchmarks/own_segments.py [--task peg-insertion] [--seeds 0,10000,10001] [--set KEY=VALUE ...]

The demo of seed 0 is recorded by the task's scripted expert; its segments, in the task's
functional frames, stand in for the trained model's predictions (`--set` changes the policy's
settings, e.g. `--set execution.tracking=compliant`). On the demo's own seed this shows whether
execution reproduces the demo; on other seeds, whether the demonstrated relation carries to a new
episode when nothing is mispredicted or misestimated. One table row per seed, from the episode's
own result.
"""

from __future__ import annotations

import argparse


class DemoSegments:
    """Predicts the demo's own relative trajectory, whatever it is shown."""

    def __init__(self, rel_traj):
        self.rel_traj = rel_traj

    def predict(self, *args, **kwargs):
        return [self.rel_traj]


def _setting(text: str) -> tuple[list[str], object]:
    import yaml

    key, sep, value = text.partition("=")
    if not sep:
        raise SystemExit(f"--set {text}: expected KEY=VALUE")
    return key.split("."), yaml.safe_load(value)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="peg-insertion")
    parser.add_argument("--seeds", default="0,10000,10001,10002,10003,10004,10005")
    parser.add_argument("--set", action="append", default=[], dest="settings", help="a policy setting")
    args = parser.parse_args()

    from foci_core.recipes.recipe import build_recipe
    from foci_core.running.built_parts import Parts

    policy_config: dict = {"type": "foci", "labels": "privileged"}
    for text in args.settings:
        path, value = _setting(text)
        node = policy_config
        for key in path[:-1]:
            node = node.setdefault(key, {})
        node[path[-1]] = value
    recipe = build_recipe(
        {"name": "own-segments", "tasks": [args.task], "pose_estimator": {"type": "gt"}, "policy": policy_config},
        "<own-segments>",
    )
    parts = Parts(recipe)
    try:
        policy = parts.policy
        task = parts.registry.task(args.task).spec
        demo = parts.true_simulator().expert_demo(task, 0)
        samples, _ = policy.training_samples([demo], task)
        first: dict = {}
        for sample in samples:
            first.setdefault((sample.kind.value, sample.instruction), sample)
        by_kind = {}
        for (kind, _), sample in first.items():
            if kind in by_kind:
                raise SystemExit(f"task '{args.task}' has two {kind} subtasks: one model per kind cannot replay both")
            by_kind[kind] = DemoSegments(sample.rel_traj)
        policy.predictors = by_kind
        print(
            f"{args.task}, the demo of seed {demo.seed}'s own segments, gt poses, "
            f"settings {args.settings or 'as default'}"
        )
        print()
        print("| seed | success | failure | reason | compliant stop |")
        print("|---|---|---|---|---|")
        for seed in (int(s) for s in args.seeds.split(",")):
            result = policy.run_episode(parts.simulator, task, seed)
            stops = [c.get("reason", "") for c in result.info.get("compliance", {}).values() if c.get("reason")]
            failure = result.failure.value if result.failure is not None else ""
            print(f"| {seed} | {result.success} | {failure} | {result.reason[:90]} | {'; '.join(stops)[:90]} |")
    finally:
        parts.close()


if __name__ == "__main__":
    main()
