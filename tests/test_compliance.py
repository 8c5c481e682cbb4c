"""The compliant final approach (`execution.tracking: compliant`): its path arithmetic, and a
blocked path in the simulator, where it stops at its force limit and position tracking does not."""

from __future__ import annotations

import numpy as np
import pytest

from foci_core.geometry.se3 import Pose


def _line(points) -> Pose:
    return Pose(np.stack([Pose.from_rt(None, np.asarray(p, float)).matrix for p in points]))


def test_search_offsets_lie_across_the_approach_within_the_radius():
    from foci_policies.compliance import search_offsets

    direction = np.array([0.3, -0.2, -0.9])
    offsets = search_offsets(direction, 0.003, 8)
    assert offsets.shape == (8, 3)
    assert np.allclose(offsets @ direction, 0.0, atol=1e-12)
    radii = np.linalg.norm(offsets, axis=1)
    assert np.all(radii <= 0.003 + 1e-12) and np.all(np.diff(radii) > 0)  # outwards
    assert np.isclose(radii[-1], 0.003)
    assert len({tuple(np.round(o, 6)) for o in offsets}) == 8
    assert search_offsets(direction, 0.0, 8).shape == (0, 3)
    assert search_offsets(direction, 0.003, 0).shape == (0, 3)


def test_the_final_stretch_is_the_last_distance_of_travel():
    from foci_policies.compliance import densify, split_final

    start = Pose.from_rt(None, np.zeros(3))
    waypoints = _line([[0, 0, -0.05], [0, 0, -0.08], [0, 0, -0.10]])
    head, final = split_final(waypoints, start, 0.03)
    assert np.allclose(head.translation, [[0, 0, -0.05], [0, 0, -0.07]])
    assert np.allclose(final.translation, [[0, 0, -0.08], [0, 0, -0.10]])
    # a stretch inside the last leg
    head, final = split_final(waypoints, start, 0.01)
    assert np.allclose(head.translation[-1], [0, 0, -0.09]) and np.allclose(final.translation, [[0, 0, -0.10]])
    # all of it
    head, final = split_final(waypoints, start, 0.5)
    assert head is None and len(final) == 3
    path = densify(final, Pose.from_rt(None, np.array([0, 0, -0.07])), 0.002)
    steps = np.linalg.norm(np.diff(np.concatenate([[[0, 0, -0.07]], path.translation]), axis=0), axis=1)
    assert np.all(steps <= 0.002 + 1e-12) and np.allclose(path.translation[-1], [0, 0, -0.10])


def test_a_policy_may_read_the_wrist_force():
    from foci_core.parts.privileged import GuardedSimulator

    class Sim:
        def wrist_force(self):
            return np.array([0.0, 0.0, 1.0])

    assert np.allclose(GuardedSimulator(Sim()).wrist_force(), [0, 0, 1])  # the robot's own sensing


@pytest.mark.sim
def test_compliant_tracking_stops_at_its_force_limit_on_a_blocked_path():
    """Down through the table where the planning scene knows of none: position tracking presses
    on with hundreds of newtons, the compliant tracker stops near its limit and says so."""
    from foci_core.plugins.registry import get_registry
    from foci_core.types import PlanningScene
    from foci_policies.config import ExecutionSettings
    from foci_policies.execution import Executor
    from tests.conftest import simulator_or_skip

    sim = simulator_or_skip(["stack-cube"])
    registry = get_registry()
    task = registry.task("stack-cube").spec
    limit = 10.0
    pressed = {}
    for mode in ("position", "compliant"):
        sim.reset(task, 0)
        executor = Executor(
            sim,
            registry.build("planner", "fcl-rrt", {}),
            registry.build("embodiment", "panda", {}),
            ExecutionSettings(tracking=mode, compliance={"final_distance": 0.15, "force_limit": limit}),
        )
        executor.prepare()
        sim.set_gripper(False, steps=5)
        assert np.linalg.norm(sim.wrist_force()) < 2.0  # at rest, touching nothing
        down = sim.tcp_pose().rotation  # pointing down
        above, below = (Pose.from_rt(down, np.array([-0.1, 0.2, z])) for z in (0.10, -0.03))  # clear of the cubes
        waypoints = executor.embodiment.from_robot(Pose(np.stack([above.matrix, below.matrix])))
        outcome = executor.move(waypoints, PlanningScene([], None, set()), closed=True, compliant=True)
        assert outcome.ok, outcome.reason
        pressed[mode] = float(np.linalg.norm(sim.wrist_force()))
        if mode == "compliant":
            assert "stopped" in outcome.reason and outcome.details["searches"] == 1, outcome.details
            assert outcome.details["left_m"] > 0.03  # the goal is 3 cm inside the table
            assert sim.tcp_pose().translation[2] > 0.0  # still above the table top
    assert pressed["position"] > 10 * limit, pressed  # what the compliant tracker prevents (about 400 N)
    assert pressed["compliant"] <= limit, pressed
