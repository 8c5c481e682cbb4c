"""A held drawer or lever moves only along its joint (`TaskSpec.jointed`): the hand goes to the
segment's first waypoint in a straight line from where it is, and is not first backed out of what
the object is jointed to (`way_in` is for a peg cut part way into its hole). turn-tap's lever sits
in its hub, so backing out turned it the wrong way by 15-24 deg, and a free path through joint
space dragged it about.

The real Panda kinematics and fcl-rrt planner; the arm goes exactly where it is sent."""

from __future__ import annotations

import numpy as np
import pytest

from foci_core.geometry.se3 import Pose
from foci_core.types import CollisionObject, Mesh, PlanningScene
from foci_planning.scenes import HOME_Q, ROBOT_BASE, down_pose, table

PIVOT = np.array([0.05, 0.085, 0.12])  # the lever's axis, 8.5 cm from the grasp


class ArmThatFollows:
    """The robot's state as the executor reads it, moved to the end of every trajectory it runs."""

    def __init__(self, planner, q):
        self.q, self.planner, self.executed = np.asarray(q, float), planner, []

    def qpos(self):
        return self.q

    def tcp_pose(self):
        return self.planner.forward_kinematics(self.q)

    def execute(self, trajectory):
        self.executed.append(trajectory)
        self.q = np.asarray(trajectory.positions[-1], float)


@pytest.fixture(scope="module")
def planner():
    from foci_core.plugins.registry import get_registry

    planner = get_registry().build("planner", "fcl-rrt", {})
    planner.setup({}, 0.05, ROBOT_BASE)
    return planner


def _mesh_box(name: str, centre, half) -> CollisionObject:
    import trimesh

    box = trimesh.creation.box(extents=2 * np.asarray(half, float))
    return CollisionObject(name, Pose.from_rt(None, centre), mesh=Mesh(np.asarray(box.vertices), np.asarray(box.faces)))


def _turned(pose: Pose, degrees: float) -> Pose:
    a = np.deg2rad(degrees)
    turn = np.eye(4)
    turn[:3, :3] = [[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]
    turn[:3, 3] = PIVOT - turn[:3, :3] @ PIVOT
    return Pose(turn @ pose.matrix)


def test_a_held_jointed_object_goes_straight_to_its_segment_without_backing_out(planner):
    from foci_core.plugins.registry import get_registry
    from foci_policies.config import ExecutionSettings
    from foci_policies.execution import Executor

    # the hand holds the lever turned 75 deg back from the segment's start: a path planned
    # through joint space over that turn strays 2.3 mm from the straight line, the tracked one not
    grasp = _turned(down_pose([0.05, 0.0, 0.12]), -70.0)
    start = planner.plan_to_pose(HOME_Q, grasp, PlanningScene([table()]))
    assert start.success, start.message
    arm = ArmThatFollows(planner, start.trajectory.positions[-1])
    embodiment = get_registry().build("embodiment", "panda", {})
    executor = Executor(arm, planner, embodiment, ExecutionSettings())
    # the lever, held below the TCP (whose z points down), sits inside the hub it turns in
    scene = PlanningScene(
        [table(), _mesh_box("hub", [0.05, 0.0, 0.07], [0.03, 0.03, 0.03])],
        attached=_mesh_box("lever", [0.0, 0.0, 0.02], [0.01, 0.01, 0.02]),
        allowed_contacts={("lever", "hub")},
    )
    robot = Pose(np.stack([_turned(grasp, 70.0 + d).matrix for d in (5.0, 40.0, 80.0)]))
    segment = embodiment.from_robot(robot)
    assert len(executor.way_in(segment, scene, "hub").matrix) == 4  # a carried object would back out

    outcome = executor.move(segment, scene, closed=True, target="hub", carried=False)
    assert outcome.ok, outcome.reason
    fk = planner.forward_kinematics
    first = arm.executed[0]
    a, b = grasp.translation, robot.matrix[0, :3, 3]
    assert np.linalg.norm(fk(first.positions[-1]).translation - b) < 0.002  # at the first waypoint
    for q in first.positions:  # along the line there
        p = fk(q).translation
        s = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
        assert np.linalg.norm(p - (a + s * (b - a))) < 0.001
    assert np.linalg.norm(fk(arm.q).translation - robot.matrix[-1, :3, 3]) < 0.002  # and on to the end


def test_what_rides_in_a_held_drawer_is_not_an_obstacle_in_its_way():
    """drawer-put: the cube put into the drawer rides in it while the drawer is pushed shut, so
    its planning scene leaves the cube out; before the cube is in, and for a held cube, nothing rides."""
    from foci_core.plugins.registry import get_registry
    from foci_policies.subtask_rules import held_object, passengers

    task = get_registry().task("drawer-put").spec
    close = len(task.subtasks) - 1  # push the drawer closed
    assert held_object(task, close) == "drawer" and passengers(task, close) == {"cube"}
    assert passengers(task, 1) == set()  # pull the drawer open: empty
    assert held_object(task, 3) == "cube" and passengers(task, 3) == set()
    pyramid = get_registry().task("stack-pyramid").spec
    assert all(passengers(pyramid, i) == set() for i in range(len(pyramid.subtasks)))
