"""Several demos of a task with a symmetric target agree on which side of it they act: the
training labels of stack-pyramid demos that put the red cube on different sides of the green one."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import simulator_or_skip
from tests.test_pipeline_sim import SMALL

pytestmark = pytest.mark.sim


def test_demos_placing_on_different_sides_of_a_cube_give_labels_that_agree():
    from foci_core.parts.privileged import LABELS, granted
    from foci_core.plugins.registry import get_registry
    from foci_core.recipes.recipe import build_recipe
    from foci_core.running.built_parts import Parts
    from foci_policies.samples import symmetric_representative, training_demos

    recipe = build_recipe(dict(SMALL, tasks=["stack-pyramid"], pose_estimator={"type": "gt"}), "<test>")
    parts = Parts(recipe, shared={"simulator": simulator_or_skip(["stack-pyramid"])})
    task = get_registry().task("stack-pyramid").spec
    sim = parts.true_simulator()
    demos = [sim.expert_demo(task, seed) for seed in (0, 1)]
    assert all(d.success for d in demos)
    # the expert chose two sides: red beside green along +y in seed 0, along +x in seed 1
    sides = []
    for d in demos:
        end = d.subtask_ends[1]
        green = symmetric_representative(d.object_poses["cube_b"][end], "cube")
        sides.append((green.inv() @ d.object_poses["cube_a"][end]).translation[:2])
    assert np.linalg.norm(sides[0] - sides[1]) > 0.04, sides

    with granted({LABELS}):  # the recorded tracks, as `labels: privileged` reads them
        demos = training_demos(demos, task, parts.pose_estimator, "privileged")
    samples = parts.policy._builder(parts.simulator, task, demos[0].seed).for_demos(demos, task)
    goals: dict[str, dict[int, np.ndarray]] = {}
    for s in samples:
        if s.kind.value == "OOI":
            goals.setdefault(s.instruction, {}).setdefault(s.demo_seed, s.rel_traj.translation[-1])
    place, stack = (goals[sub.instruction] for sub in task.subtasks if sub.kind.value == "OOI")
    # aligned: both demos say the same side, for the red cube and for the blue one on top of both
    assert np.linalg.norm(place[0] - place[1]) < 0.01, place
    assert np.linalg.norm(stack[0] - stack[1]) < 0.01, stack
    np.testing.assert_allclose(stack[0][:2], place[0][:2] / 2, atol=0.006)
