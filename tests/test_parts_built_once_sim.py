"""Parts are built once, where they are used: an episode builds the parts its policy uses (and
the simulator and grounding), no others, and the Foci policy's interaction models are made of the
recipe's encoders and goal head, the instances the run built, not of copies built again."""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.sim

MODEL_PARTS = ("pointcloud_encoder", "text_encoder", "goal_head")


def test_an_episode_builds_the_parts_its_policy_uses_and_the_foci_model_is_made_of_them():
    from foci_core.recipes.recipe import build_recipe
    from foci_core.running.built_parts import Parts
    from foci_policies.model.config import ModelConfig
    from foci_policies.model.model import build_model
    from tests.conftest import simulator_or_skip

    sim = simulator_or_skip(["stack-cube"])
    base = {"name": "once", "tasks": ["stack-cube"], "text_encoder": {"type": "hash", "dim": 16}}
    replay = Parts(build_recipe(dict(base, policy="replay"), "<test>"), shared={"simulator": sim})
    replay.begin_episode(0)
    assert "policy" in replay.built and "pose_estimator" in replay.built
    assert not set(MODEL_PARTS) & set(replay.built)  # the replay policy learns no network

    foci = Parts(build_recipe(dict(base, policy="foci"), "<test>"), shared={"simulator": sim})
    foci.begin_episode(0)
    policy = foci.policy
    assert all(policy.model_parts[kind] is foci.get(kind) for kind in MODEL_PARTS)
    # the model the policy trains and loads is made of those instances
    built = build_model(ModelConfig(**policy.model_config()), foci.registry, policy._given_parts())
    assert built.text_encoder is foci.get("text_encoder")
