"""How many training samples the alignment of symmetric targets across demos turns, per task.

    python benchmarks/demo_alignment.py DEMOS_DIR [--recipe recipes/suite.yaml] [--tasks a,b] [--json]

DEMOS_DIR holds `<task>.h5` files (a run's or an ablation's demos folder). The recipe's policy
builds each task's training samples from all of the task's demos, as its train stage does
(labels, estimator and all), and this counts the samples whose target frame
`SampleBuilder.aligned_frame` turns to agree with the first demo (docs/perception.md, "Several
demos, one side"). A task with no turned sample trains exactly as it did before the alignment.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("demos_dir", type=Path)
    parser.add_argument("--recipe", default=str(Path(__file__).resolve().parents[1] / "recipes" / "suite.yaml"))
    parser.add_argument("--tasks", default=None, help="comma-separated (default: the recipe's)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()

    from foci_core.data.demofile import read_demos
    from foci_core.plugins.registry import get_registry
    from foci_core.recipes.recipe import load_recipe
    from foci_core.running.built_parts import Parts
    from foci_policies.samples import SampleBuilder

    recipe = load_recipe(args.recipe)
    parts = Parts(recipe)
    tally = {"turned": 0, "checked": 0}
    aligned = SampleBuilder.aligned_frame

    def counted(self, *a, **k):
        turn = aligned(self, *a, **k)
        tally["checked"] += 1
        tally["turned"] += turn is not None
        return turn

    SampleBuilder.aligned_frame = counted
    rows = []
    try:
        for name in args.tasks.split(",") if args.tasks else recipe.model.tasks:
            task = get_registry().task(name).spec
            demos = read_demos(args.demos_dir / f"{name}.h5")
            tally.update(turned=0, checked=0)
            samples, _ = parts.policy.training_samples(demos, task)
            rows.append({"task": name, "demos": len(demos), "samples": len(samples), **tally})
            if not args.json:
                print(
                    f"{name}: {len(demos)} demos, {len(samples)} samples, "
                    f"{tally['turned']} of {tally['checked']} turned",
                    flush=True,
                )
    finally:
        parts.close()
    if args.json:
        print(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
