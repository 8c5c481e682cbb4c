"""Closed loop (`policy.execution.closed_loop`): the target moved after the grasp, or while the
place is tracked, and the policy still stacks the cube, where open loop misses it."""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.sim


def _parts(recipe: dict, disturbance: dict):
    from foci_core.recipes.recipe import build_recipe
    from foci_core.running.built_parts import Parts

    return Parts(
        build_recipe(
            dict(recipe, simulator={"type": "maniskill", "perturbations": {"disturbance": disturbance}}), "<test>"
        )
    )


def _play(parts, run, seed: int, closed: bool, every: int = 0):
    from foci_core.plugins.registry import get_registry

    policy = parts.policy
    policy.load(run / "checkpoints" / "stack-cube")
    policy.config.execution.closed_loop = closed
    policy.config.execution.feedback.every_steps = every
    parts.begin_episode(seed)
    return policy.run_episode(parts.simulator, get_registry().task("stack-cube").spec, seed)


def test_the_target_moved_after_the_grasp_is_seen_again_and_stacked_on(panda_stack_cube_run):
    recipe, run = panda_stack_cube_run
    parts = _parts(recipe, {"when": "grasp", "object": "target", "shift": [0.05, 0.08], "yaw_deg": [10, 30]})
    try:
        open_loop = _play(parts, run, 10001, closed=False)
        moved = parts.true_simulator().episode_notes()["disturbance"]
        assert moved["object"] == "cube_b" and moved["shift_m"] >= 0.05
        assert not open_loop.success  # placed where the green cube was
        closed_loop = _play(parts, run, 10001, closed=True)
        assert parts.true_simulator().episode_notes()["disturbance"] == moved  # the same disturbance
        assert closed_loop.success, closed_loop.to_dict()
        seen = closed_loop.info["regrounded"]
        assert [s["object"] for s in seen] == ["cube_b"] and seen[0]["moved_m"] == pytest.approx(
            moved["moved_m"], abs=0.01
        )
    finally:
        parts.close()


def test_a_move_while_tracking_is_replanned_along_a_collision_free_path(panda_stack_cube_run):
    from foci_planning.verify import IndependentChecker

    recipe, run = panda_stack_cube_run
    parts = _parts(recipe, {"when": "step", "step": 70, "object": "cube_b", "shift": [0.05, 0.08], "yaw_deg": [10, 30]})
    try:
        assert not _play(parts, run, 10001, closed=True, every=0).success  # seen only at the segment's start
        result = _play(parts, run, 10001, closed=True, every=10)
        assert result.success, result.to_dict()
        assert result.info["regrounded"][0]["step"] > 70  # seen at a look while tracking
        executor = parts.policy.executor(parts.simulator)
        assert executor.replanned
        kin = parts.policy.planner.kin
        for trajectory, scene in executor.replanned:
            checker = IndependentChecker(kin, kin.description.srdf, scene)
            assert checker.path_contacts(trajectory.positions, 0.005) == []
    finally:
        parts.close()


def test_a_grasp_that_closed_on_nothing_is_tried_once_more(panda_stack_cube_run):
    recipe, run = panda_stack_cube_run
    # the red cube taken away as the hand comes down on it
    parts = _parts(recipe, {"when": "step", "step": 20, "object": "cube_a", "shift": [0.06, 0.08], "yaw_deg": [10, 30]})
    try:
        assert _play(parts, run, 10001, closed=False).failure.value == "grasp"
        result = _play(parts, run, 10001, closed=True)
        assert result.info["empty_grasps"] == [0]  # the fingers said so: nothing between them
        assert result.success, result.to_dict()
    finally:
        parts.close()


def test_a_run_folder_opened_again_plays_an_episode_as_eval_does(panda_stack_cube_run):
    """`foci_core.running.replay_runs`, what the diagnosis scripts open a run with: the run's own recipe
    and checkpoint, the same episode as `foci eval` plays it."""
    from foci_core.running.replay_runs import open_run

    _, run_dir = panda_stack_cube_run
    run = open_run(run_dir, ["policy.execution.closed_loop=true"])
    try:
        assert run.recipe.parts["policy"].config.execution.closed_loop and set(run.checkpoints) == {"stack-cube"}
        first = run.play("stack-cube", 10001)
        again = run.play("stack-cube", 10001)
        assert first.success and again.success
        assert first.info["predicted_tcp"] == again.info["predicted_tcp"]  # the seed alone decides
    finally:
        run.close()
