"""The fingers' measured opening reaches a grounding (`RobotState.gripper_width`, from
`Observation.gripper_width`), and the self-filter poses the fingers at it."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

pytestmark = pytest.mark.sim


def _recall(found, observation, robot_truth) -> float:
    _, index = cKDTree(observation.frame.points).query(found, k=1)
    return len(np.intersect1d(index, robot_truth)) / len(robot_truth)


def test_the_measured_opening_poses_the_fingers_of_the_self_filter():
    from foci_core.parts.grounding import Grounder
    from foci_core.parts.privileged import GT_MASKS, granted, privileged
    from foci_core.plugins.registry import get_registry
    from foci_core.types import RobotState
    from tests.conftest import simulator_or_skip

    simulator = simulator_or_skip(["stack-cube"])
    registry = get_registry()
    task = registry.task("stack-cube").spec
    opened = simulator.reset(task, 0)
    assert opened.gripper_width == pytest.approx(simulator.gripper_width())
    simulator.set_gripper(True)  # closed on nothing: the fingers meet
    closed = simulator.observe()
    assert closed.gripper_width == pytest.approx(simulator.gripper_width())
    assert closed.gripper_width < opened.gripper_width - 0.05
    grounding = registry.build("grounding", "model-search")
    with granted({GT_MASKS}), privileged(GT_MASKS):  # scoring only
        _, robot_truth, _ = closed.frame.segmentation.read()
    grounder = Grounder(grounding)  # the pipeline's path: the observation's width in the robot state
    grounder.start(simulator, task)
    measured = _recall(grounder.observation(closed).robot_cloud, closed, robot_truth)
    assert measured >= 0.95, f"the self-filter took {measured:.1%} of the robot"
    # told the fingers stand open, it poses them there and misses the closed fingers' points
    robot = RobotState(
        closed.qpos,
        closed.tcp_pose,
        True,
        simulator.robot_description(),
        simulator.robot_base_pose(),
        gripper_width=opened.gripper_width,
    )
    models = {n: simulator.object_mesh(n) for n in task.objects}
    wrong = _recall(grounding.ground(closed.frame, robot, task, models).robot_cloud, closed, robot_truth)
    assert wrong < measured - 0.005
