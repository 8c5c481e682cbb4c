"""A grasp of a symmetric object that cannot be followed is taken from the object's other sides
(`ExecutionSettings.symmetry_turns`): a cube's quarter turns about the vertical, tried before
anything moves; so is the place of a held symmetric object, the hand going round it
(`Executor.move(check_whole=True)`, `move_first_that_plans`)."""

from __future__ import annotations

import numpy as np
import pytest

from foci_core.geometry.se3 import Pose
from foci_core.geometry.symmetry import get_symmetry, upright_turns
from foci_core.parts.privileged import grant_part
from tests.conftest import simulator_or_skip


def _angle(rotation: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(rotation) - 1) / 2, -1, 1))))


@pytest.mark.parametrize(
    "name, turns",
    [
        ("cube", [0, 90, 90, 180]),
        ("box", [0, 180]),
        ("none", [0]),
        ("square-prism-z", [0, 90, 90, 180]),
        ("flip-x", [0]),
        ("axial-z", [0, 90, 90, 180]),
        ("sphere", [0, 90, 90, 180]),
    ],
)
def test_upright_turns_carry_the_object_onto_itself_about_the_vertical(name, turns):
    rng = np.random.default_rng(3)
    pose = Pose.from_axis_angle(np.array([0.0, 0.0, rng.uniform(-3, 3)]), rng.uniform(-0.3, 0.3, 3))
    found = upright_turns(pose, name)
    assert [round(_angle(w.rotation)) for w in found] == turns
    sym = get_symmetry(name)
    for w in found:
        assert np.allclose(w.rotation[:, 2], [0, 0, 1])  # about the vertical
        assert np.allclose((w @ pose).translation, pose.translation)  # through the object's origin
        g = pose.rotation.T @ (w @ pose).rotation  # the object's own frame turned by a symmetry
        if sym.full:
            continue
        if sym.axis is not None:
            assert np.allclose(g @ sym.axis, sym.axis)
        else:
            assert min(np.abs(g - r).max() for r in sym.rotations) < 1e-9


def test_a_cube_lying_on_its_side_still_turns_about_the_vertical_and_a_leaning_axis_does_not():
    on_side = Pose.from_axis_angle(np.array([np.pi / 2, 0.0, 0.0]), np.zeros(3))
    assert len(upright_turns(on_side, "cube")) == 4
    assert len(upright_turns(on_side, "square-prism-z")) == 2  # on its side: only the half turn is left
    leaning = Pose.from_axis_angle(np.array([np.radians(30), 0.0, 0.0]), np.zeros(3))
    assert len(upright_turns(leaning, "axial-z")) == 1


def test_a_held_cubes_place_turned_keeps_the_cube_where_it_was_and_moves_the_hand_round_it():
    from foci_core.geometry.symmetry import rotation_error
    from foci_core.plugins.registry import get_registry
    from foci_policies.config import ExecutionSettings
    from foci_policies.episode import EpisodeState

    task = get_registry().task("stack-cube").spec
    place = task.subtasks[1]
    episode = EpisodeState(None, task, 0, None, ExecutionSettings())
    rng = np.random.default_rng(0)
    episode.estimates = {
        n: Pose.from_axis_angle(np.array([0, 0, rng.uniform(-3, 3)]), rng.uniform(-0.2, 0.2, 3)) for n in task.objects
    }
    episode.grasp_offset = Pose.from_rt(np.diag([1.0, -1.0, -1.0]), np.array([0.004, 0.0, 0.01]))  # a bit off-centre
    goal = episode.estimates[place.target] @ Pose.from_rt(None, np.array([0, 0, 0.04]))
    held = Pose(np.stack([(goal @ Pose.from_rt(None, np.array([0, 0, z]))).matrix for z in (0.06, 0.02, 0.0)]))
    tcp = held @ episode.grasp_offset
    turned = episode.turned(place, tcp)
    assert len(turned) == 3
    for alternative in turned:
        cube = alternative @ episode.grasp_offset.inv()
        assert np.allclose(cube.translation, held.translation)  # the same room at every waypoint
        assert np.allclose(rotation_error(cube.rotation, held.rotation, "cube"), 0, atol=1e-6)
        assert np.linalg.norm(alternative.translation - tcp.translation, axis=-1).min() > 0.005  # the hand went round
        assert np.allclose(alternative.rotation[:, :, 2], tcp.rotation[:, :, 2])  # still pointing down
    episode.grasp_offset = None
    assert episode.turned(place, tcp) == []  # nothing held


@pytest.mark.sim
def test_a_grasp_blocked_by_a_wall_is_taken_from_the_cubes_other_side():
    """A wall stands where the open fingers of the first grasp go down. Planned whole first, that
    grasp fails without moving the arm; the cube's quarter turn is then planned and moved."""
    from foci_core.plugins.registry import get_registry
    from foci_core.types import CollisionObject
    from foci_policies.config import ExecutionSettings
    from foci_policies.episode import EpisodeState
    from foci_policies.execution import Executor, move_first_that_plans

    registry = get_registry()
    task = registry.task("stack-cube").spec
    sim = simulator_or_skip(["stack-cube"])
    observation = sim.reset(task, 3)
    settings = ExecutionSettings()
    executor = Executor(
        sim, registry.build("planner", "fcl-rrt", {}), registry.build("embodiment", "panda", {}), settings
    )
    executor.prepare()
    episode = EpisodeState(sim, task, 3, executor, settings)
    episode.begin(observation)
    gt = registry.build("pose_estimator", "gt", {})
    grant_part(gt)  # as the pipeline grants the recipe's parts what they declare
    episode.estimate_all(observation, gt)
    grasp = task.subtasks[0]
    cube = episode.estimates[grasp.target]

    # down at the cube, the fingers opening along the cube's y axis; a wall 5 cm out along it
    down = cube.rotation @ np.diag([1.0, -1.0, -1.0])
    waypoints = Pose(np.stack([Pose.from_rt(down, cube.translation + [0, 0, z]).matrix for z in (0.10, 0.05, 0.0)]))
    wall = CollisionObject(
        "wall",
        Pose.from_rt(cube.rotation, cube.translation + cube.rotation @ [0, 0.05, 0.01]),
        box_half_extents=np.array([0.03, 0.005, 0.03]),
    )
    scene = episode.scene(0, grasp)
    scene.obstacles.append(wall)
    approach = episode.approach_scene(0, grasp)
    approach.obstacles.append(wall)
    move = dict(scene=scene, closed=False, approach_scene=approach, target=grasp.target)

    before = sim.qpos().copy()
    blocked = executor.move(waypoints, check_whole=True, **move)
    assert not blocked.ok and not blocked.moved and "tracking" in blocked.reason and "wall" in blocked.reason
    assert np.allclose(sim.qpos(), before), "the arm moved for a grasp that was not planned whole"

    turned = episode.turned(grasp, waypoints)
    assert len(turned) == 3
    outcome, chosen = move_first_that_plans(executor, [waypoints, *turned], **move)
    assert outcome.ok, outcome.reason
    assert chosen in (1, 2), "a quarter turn was to be taken"
    fingers = executor.canonical_tcp().rotation[:, 1]  # the axis the fingers open along, now
    assert abs(fingers @ (cube.rotation @ [0, 1, 0])) < 0.1  # across the wall, not towards it

    blind = EpisodeState(sim, task, 3, executor, ExecutionSettings(symmetry_turns=False))
    blind.estimates = dict(episode.estimates)
    assert blind.turned(grasp, waypoints) == []  # turned off
