"""Honest evaluation on the real simulator: obstacles nobody told the policy about, training
labels from estimated poses, and the third frame of pushing tasks."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest

from foci_core.parts.privileged import HONEST_REASONS, LABELS, counting_reads, granted
from tests.conftest import simulator_or_skip
from tests.test_pipeline_sim import SMALL, DemoSegmentPredictor

pytestmark = [pytest.mark.sim, pytest.mark.slow]


@contextlib.contextmanager
def _parts(tasks: list[str], **simulator):
    """The parts of a small registration recipe: on the session's warm simulator where the
    recipe's simulator is the default one (every reset rebuilds the scene, so an episode depends
    on its seed alone), else on a simulator of their own, closed after."""
    from foci_core.recipes.recipe import build_recipe
    from foci_core.running.built_parts import Parts

    data = dict(
        SMALL, tasks=tasks, pose_estimator={"type": "registration"}, simulator={"type": "maniskill", **simulator}
    )
    recipe = build_recipe(data, "<test>")
    if not simulator:
        yield Parts(recipe, shared={"simulator": simulator_or_skip(tasks)})
        return
    parts = Parts(recipe)
    try:
        yield parts
    finally:
        parts.close()


def _oracle(policy, demo, task):
    """The policy's model replaced by the demo's own training labels (perceived poses, the
    frames the policy's estimates give) and pushes: a test of the execution chain, not the model."""
    from foci_core.parts.privileged import guard_demo
    from foci_policies.pushing import cut_at_contact
    from foci_policies.samples import training_demos

    perceived = training_demos([guard_demo(demo)], task, policy.pose_estimator, "estimated")[0]
    cut, pushes = cut_at_contact(perceived, task)
    labels = {}
    for sample in policy._builder(policy.simulator, task, demo.seed).for_demo(cut, task):
        labels.setdefault(sample.instruction, sample.rel_traj)  # from the first observation
    oracle = DemoSegmentPredictor(labels)
    policy.predictors = {"GOI": oracle, "OOI": oracle}
    policy.push_goals = {task.name: pushes}


def test_policy_plans_around_a_barrier_it_only_sees():
    """A wall stands between the two cubes; nothing but the camera tells the policy of it."""
    from foci_core.perception.obstacles import TABLE, observed_obstacles
    from foci_core.plugins.registry import get_registry

    barrier = {"between": ["cube_a", "cube_b"], "half_size": [0.01, 0.07, 0.1]}
    with _parts(["stack-cube"], perturbations={"barriers": [barrier]}) as parts:
        task = get_registry().task("stack-cube").spec
        sim = parts.true_simulator()
        demo = sim.expert_demo(task, 3)  # the expert plans with the true scene, wall included
        assert demo.success, demo.meta.get("expert_failure")
        policy = parts.policy
        _oracle(policy, demo, task)
        obs = sim.reset(task, 3)  # the reset places the wall
        wall_pose = next(o.pose for o in sim.collision_objects() if o.name == "foci_barrier_0")
        seen = [o for o in observed_obstacles(obs.scene_cloud, sim.robot_base_pose()) if o.name != TABLE]
        top = wall_pose.translation + [0.0, 0.0, 0.09]
        assert any(
            np.all(np.abs((np.linalg.inv(o.pose.matrix) @ np.r_[top, 1])[:3]) <= o.box_half_extents + 0.01)
            for o in seen
        ), "the wall's top is not among the observed obstacles"
        with counting_reads() as reads:
            result = policy.run_episode(parts.simulator, task, 3)
        assert result.success, result.to_dict()
        assert set(reads) <= HONEST_REASONS
        after = next(o.pose for o in sim.collision_objects() if o.name == "foci_barrier_0")
        assert np.linalg.norm(after.translation - wall_pose.translation) < 0.005, "the arm hit the wall"
        # the control: blind to clutter (nothing above the table counts), the same policy hits it
        from foci_core.perception.obstacles import ObservedSceneConfig

        policy.config.execution.observed_scene = ObservedSceneConfig(min_height=0.01, max_height=0.0101)
        blind = policy.run_episode(parts.simulator, task, 3)
        knocked = next(o.pose for o in sim.collision_objects() if o.name == "foci_barrier_0")
        assert not blind.success or np.linalg.norm(knocked.translation - wall_pose.translation) > 0.01


def test_estimated_labels_agree_with_the_recorded_ones():
    """Training samples from poses the estimator saw agree with those from the recorded tracks."""
    from foci_core.parts.privileged import guard_demo
    from foci_core.plugins.registry import get_registry
    from foci_policies.samples import training_demos

    with _parts(["stack-cube"]) as parts:
        task = get_registry().task("stack-cube").spec
        demo = guard_demo(parts.true_simulator().expert_demo(task, 3))
        policy = parts.policy
        builder = policy._builder(parts.simulator, task, 3)
        estimated = builder.for_demos(training_demos([demo], task, parts.pose_estimator, "estimated"), task)
        with granted({LABELS}):  # as `labels: privileged` is granted to the policy that names it
            recorded = builder.for_demos(training_demos([demo], task, parts.pose_estimator, "privileged"), task)
        assert len(estimated) == len(recorded) >= 2
        for a, b in zip(estimated, recorded):
            assert a.instruction == b.instruction
            gap = np.linalg.norm(a.rel_traj.translation - b.rel_traj.translation, axis=-1)
            assert gap.max() < 0.005, f"{a.instruction}: labels {gap.max() * 1000:.1f} mm apart"
            turn = a.rel_traj.inv() @ b.rel_traj
            angle = np.degrees(np.arccos(np.clip((np.trace(turn.rotation, axis1=-2, axis2=-1) - 1) / 2, -1, 1)))
            assert angle.max() < 3.0, f"{a.instruction}: labels {angle.max():.1f} deg apart"


@pytest.mark.parametrize("task_name", ["poke-cube", "pull-cube-tool"])
def test_pushing_tasks_succeed_from_the_demo_segments_and_push(task_name):
    """The tool relates to the cube up to their contact; the cube then goes to where the goal frame
    (the target marker, the robot's base) says, on the demo's seed and on another one."""
    from foci_core.plugins.registry import get_registry

    with _parts([task_name]) as parts:
        task = get_registry().task(task_name).spec
        demo = parts.true_simulator().expert_demo(task, 0)
        assert demo.success
        _oracle(parts.policy, demo, task)
        push = parts.policy.push_goals[task_name][1]
        assert abs(np.linalg.norm(push.direction) - 1) < 1e-6
        results = {seed: parts.policy.run_episode(parts.simulator, task, seed) for seed in (0, 10001, 10002)}
        # the demo's own seed must work; of unseen ones, most (a tool can still slip in the hand)
        assert results[0].success, results[0].to_dict()
        assert sum(r.success for r in results.values()) >= 2, {s: r.to_dict() for s, r in results.items()}
        assert all(r.info["pushed_m"] > 0.03 for r in results.values() if r.success)


def test_multitask_model_predicts_each_tasks_goal(tmp_path):
    """`policy.multitask`: one GOI and one OOI model over two tasks' demos, the instruction
    telling the tasks apart; each task's goal comes back from its own observation."""
    from foci_core.recipes.recipe import build_recipe
    from foci_core.running.checkpoints import resolve_marker
    from foci_core.running.pipeline import Pipeline
    from foci_policies.samples import training_demos

    data = dict(SMALL, tasks=["stack-cube", "place-sphere"], pose_estimator={"type": "registration"})
    data["policy"] = {**SMALL["policy"], "multitask": True, "training": {**SMALL["policy"]["training"], "steps": 250}}
    pipeline = Pipeline(build_recipe(data, "<test>"), tmp_path / "run")
    pipeline.run(["demos", "train"])
    shared = tmp_path / "run" / "checkpoints" / "all-tasks"
    assert (shared / "DONE").is_file() and (shared / "training.json").is_file()
    for task in pipeline.tasks():
        assert resolve_marker(pipeline.checkpoint_dir(task)).resolve() == shared.resolve()
    policy = pipeline.parts.policy
    policy.load(shared)
    try:
        for task in pipeline.tasks():
            demos = training_demos(pipeline.load_demos(task), task, pipeline.parts.pose_estimator, "estimated")
            samples = policy._builder(pipeline.parts.simulator, task, demos[0].seed).for_demos(demos, task)
            ooi = [s for s in samples if s.kind.value == "OOI"][0]
            goal = policy.predictors["OOI"].predict(ooi.source_cloud, ooi.target_cloud, ooi.instruction)[0, -1]
            error = np.linalg.norm(goal.translation - ooi.rel_traj[len(ooi.rel_traj) - 1].translation)
            assert error < 0.02, f"{task.name}: goal {error * 100:.1f} cm off"
    finally:
        pipeline.parts.close()
