"""The Foci policy's execution, apart from its model: with gt poses, the demo's own interaction
segments (the training labels, in the functional frames of the task) insert the peg on the demo's
own seed and on an episode whose peg is 1.6 cm longer and whose hole is elsewhere. A failure here
is the frames', the grasp offset's, the planner's or the tracker's, never the learning's.

The insertion segment starts with the peg already part way into the hole (where the change
points cut it), and the arm holding the peg rests 2-3 mm low: without the way in from outside
(`Executor.way_in`) and the sag cancelled at rest (`Executor.come_to_rest`) the peg met the
box's face on both seeds."""

from __future__ import annotations

import pytest

pytestmark = [pytest.mark.sim, pytest.mark.filterwarnings("ignore::DeprecationWarning")]


class DemoSegments:
    """Stands in for a trained model: predicts the demo's own relative trajectory."""

    def __init__(self, rel_traj):
        self.rel_traj = rel_traj

    def predict(self, *args, **kwargs):
        return [self.rel_traj]


def test_gt_foci_executing_the_demos_own_segments_inserts_the_peg_on_the_demos_seed_and_another():
    from foci_core.recipes.recipe import build_recipe
    from foci_core.running.built_parts import Parts
    from tests.conftest import simulator_or_skip

    sim = simulator_or_skip(["peg-insertion"])
    recipe = build_recipe(
        {
            "name": "own-segments",
            "tasks": ["peg-insertion"],
            "pose_estimator": {"type": "gt"},
            "policy": {"type": "foci", "labels": "privileged"},
        },
        "<test>",
    )
    parts = Parts(recipe, shared={"simulator": sim})
    policy = parts.policy
    task = parts.registry.task("peg-insertion").spec
    demo = sim.expert_demo(task, 0)
    samples, _ = policy.training_samples([demo], task)
    first = {}
    for sample in samples:  # one subtask per kind: grasp the peg, insert it
        first.setdefault(sample.kind.value, sample)
    assert set(first) == {"GOI", "OOI"}
    policy.predictors = {kind: DemoSegments(s.rel_traj) for kind, s in first.items()}
    for seed in (demo.seed, 10006):  # 10006: a peg half length of 0.123 m against the demo's 0.107
        result = policy.run_episode(parts.simulator, task, seed)
        assert result.success, result.to_dict()
        assert max(t for t, _ in result.info["pose_errors"].values()) < 1e-6  # gt: the frames are exact
