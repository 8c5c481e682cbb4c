"""The Foci policy's execution, apart from its model: with gt poses, the demo's own interaction
segments (the training labels, in the functional frames of the task) executed on the demo's own
seed insert the peg. A failure here is the frames', the grasp offset's, the planner's or the
tracker's, never the learning's."""

from __future__ import annotations

import pytest

pytestmark = [pytest.mark.sim, pytest.mark.filterwarnings("ignore::DeprecationWarning")]


class DemoSegments:
    """Stands in for a trained model: predicts the demo's own relative trajectory."""

    def __init__(self, rel_traj):
        self.rel_traj = rel_traj

    def predict(self, *args, **kwargs):
        return [self.rel_traj]


def test_gt_foci_executing_the_demos_own_segments_inserts_the_peg_on_the_demos_seed():
    from foci_core.pipeline import Parts
    from foci_core.recipe import build_recipe
    from tests.conftest import simulator_or_skip

    sim = simulator_or_skip(["peg-insertion"])
    recipe = build_recipe({"name": "own-segments", "tasks": ["peg-insertion"], "pose_estimator": {"type": "gt"},
                           "policy": {"type": "foci", "labels": "privileged"}}, "<test>")
    parts = Parts(recipe, shared={"simulator": sim})
    policy = parts.policy
    task = parts.registry.task("peg-insertion").spec
    demo = sim.expert_demo(task, 0)
    samples, _ = policy._samples([demo], task)
    first = {}
    for sample in samples:  # one subtask per kind: grasp the peg, insert it
        first.setdefault(sample.kind.value, sample)
    assert set(first) == {"GOI", "OOI"}
    policy.predictors = {kind: DemoSegments(s.rel_traj) for kind, s in first.items()}
    result = policy.run_episode(parts.simulator, task, demo.seed)
    assert result.success, result.to_dict()
    assert max(t for t, _ in result.info["pose_errors"].values()) < 1e-6  # gt: the frames are exact
