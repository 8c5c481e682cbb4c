"""Foci end to end on crank-turn: one demo recorded, segmented and learnt by a small model with
`horizon: auto`, then the policy turns the crank the full turn the task's success asks, on the
demo's own seed. The crank ends where it started, so only waypoints that carry the circle move
it at all (a static goal is its start pose). The turn is learnt in the arm's frame as the turn
began, so the same circle serves every seed (372 degrees on seed 0 when this test was written;
the demo's expert goes 385-410)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from tests.conftest import foci_here

pytestmark = [pytest.mark.sim, pytest.mark.slow]

DEMO_SEED = 0
CRANK = {
    "name": "crank-small",
    "tasks": ["crank-turn"],
    "demos": {"count": 1, "seed": DEMO_SEED},
    "evaluation": {"episodes": 1, "runs": 1, "seed": 10000, "plot_episodes": []},
    "simulator": {"type": "maniskill"},
    "segmenter": {"type": "pelt", "penalty": 0.6},
    "pose_estimator": {"type": "gt"},
    "pointcloud_encoder": {"type": "pointnet2"},
    "text_encoder": {"type": "hash"},
    "goal_head": {"type": "gmm", "components": 2, "hidden": 64},
    "planner": {"type": "fcl-rrt"},
    "embodiment": {"type": "panda"},
    "policy": {
        "type": "foci",
        "horizon": "auto",
        "width": 32,
        "heads": 2,
        "num_points": 256,
        "samples": 2,
        "training": {"steps": 300, "batch_size": 4, "lr": 0.001, "threads": 1},
    },
}


def test_foci_from_one_demo_turns_the_crank_a_full_turn_on_the_demo_seed(tmp_path: Path):
    import json

    from foci_core.plugins.registry import get_registry
    from foci_core.recipes.recipe import load_recipe
    from foci_core.running.built_parts import Parts

    recipe_file = tmp_path / "crank.yaml"
    recipe_file.write_text(yaml.safe_dump(CRANK, sort_keys=False))
    out = tmp_path / "run"
    ran = foci_here("run", recipe_file, "--out", out, "--stage", "demos", "--stage", "segments", "--stage", "train")
    assert ran.returncode == 0, ran.stdout[-3000:] + ran.stderr[-3000:]
    checkpoint = out / "checkpoints" / "crank-turn"
    manifest = json.loads((checkpoint / "policy.json").read_text())
    assert manifest["horizon"] == "auto"
    parts = Parts(load_recipe(recipe_file))
    try:
        policy = parts.policy
        policy.load(checkpoint)
        assert policy.predictors["OOI"].horizon > 10  # the turn is many waypoints, not three
        task = get_registry().task("crank-turn").spec
        result = policy.run_episode(parts.simulator, task, DEMO_SEED)
        turned = float(parts.true_simulator().env.evaluate()["turned"][0])
        assert turned >= 2 * np.pi and result.success, (np.degrees(turned), result.to_dict())
    finally:
        parts.close()
