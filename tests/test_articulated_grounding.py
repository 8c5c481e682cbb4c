"""An articulated object's joint, as its model gives it (`foci_core.types.Joint`), and the
`model-search` grounding's articulated fit: a drawer flush in its cabinet, both painted a colour
that neither scanned model has, is one cluster of points; fitted as the cabinet's pose with the
drawer's joint value it is cut into the two (`foci_perception.grounding.articulated`).

Fast tests on joints and on a picture ray-cast from box meshes; simulator tests (marked `sim`)
that the joints the simulator reads agree with where its links are, and that the rendered
open-drawer and turn-tap scenes under `object_colour` are cut apart."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial import cKDTree

from foci_core.geometry.se3 import Pose, axis_angle_to_matrix
from foci_core.types import InteractionKind, Joint, Mesh, RobotState, SubtaskSpec, TaskSpec
from foci_perception.synthetic import _box, look_at_camera
from tests.box_meshes import boxes, open_box
from tests.test_grounding_model_search import _URDF, _frame, _iou

D, W, H, T = 0.14, 0.12, 0.24, 0.012  # the cabinet's half depth, half width, height, wall
CABINET = open_box(D, W, H, T)
# the drawer: a tray behind its front panel, flush with the cabinet's front, and a bar handle
DRAWER = boxes(
    ((D - T / 2, 0, H / 2), (T / 2, W - T - 0.003, H / 2 - T - 0.003)),
    ((0.0, 0, T + 0.01), (D - T, W - T - 0.006, 0.004)),
    ((D + 0.03, 0, 0.7 * H), (0.006, 0.05, 0.006)),
    ((D + 0.015, 0.04, 0.7 * H), (0.015, 0.005, 0.005)),
    ((D + 0.015, -0.04, 0.7 * H), (0.015, 0.005, 0.005)),
)
SLIDE = Joint("cabinet", "prismatic", Pose(), Pose(), (0.0, 0.2))  # along the cabinet's +x
RED, GREEN, PAINT = (200, 30, 25), (30, 180, 40), (120, 60, 200)


def _coloured(mesh: Mesh, rgb, joint: Joint | None = None) -> Mesh:
    return Mesh(mesh.vertices, mesh.faces, np.tile(np.array(rgb, np.uint8), (len(mesh.vertices), 1)), joint=joint)


def test_a_joint_carries_its_child_along_and_about_its_axis():
    up = Pose.from_rt(axis_angle_to_matrix(np.array([0.0, -np.pi / 2, 0.0])), [0.0, 0.0, 0.1])  # x onto +z
    hinge = Joint("base", "revolute", up, Pose.from_rt(up.rotation, np.zeros(3)), (-1.0, 2.0))
    lever_tip = np.array([[0.1, 0.0, 0.0]])
    turned = hinge.child_in_parent(np.pi / 2).apply(lever_tip)
    np.testing.assert_allclose(turned, [[0.0, 0.1, 0.1]], atol=1e-9)  # a quarter turn about the vertical
    np.testing.assert_allclose(hinge.child_in_parent(0.0).apply(lever_tip), [[0.1, 0.0, 0.1]], atol=1e-9)
    np.testing.assert_allclose(SLIDE.child_in_parent(0.05).translation, [0.05, 0.0, 0.0])
    half = SLIDE.scaled(0.5)
    assert half.limits == (0.0, 0.1)  # a slide's travel scales with the model, a hinge's angle does not
    assert hinge.scaled(0.5).limits == (-1.0, 2.0)
    np.testing.assert_allclose(hinge.scaled(0.5).in_parent.translation, [0.0, 0.0, 0.05])
    back = Joint.from_dict(hinge.to_dict())
    np.testing.assert_allclose(back.child_in_parent(0.7).matrix, hinge.child_in_parent(0.7).matrix)
    assert (back.parent, back.kind, back.limits) == ("base", "revolute", (-1.0, 2.0))


def test_a_demo_file_keeps_each_models_joint(tmp_path):
    from foci_core.data.demofile import read_demos, write_demos
    from foci_core.types import Demo

    drawer = _coloured(DRAWER, GREEN, SLIDE)
    demo = Demo(
        task="drawer",
        seed=3,
        tcp_poses=Pose(np.stack([np.eye(4)] * 2)),
        gripper_closed=np.zeros(2, bool),
        qpos=np.zeros((2, 7)),
        object_poses={"drawer": Pose(np.stack([np.eye(4)] * 2)), "cabinet": Pose(np.stack([np.eye(4)] * 2))},
        observations={},
        meshes={"drawer": drawer, "cabinet": _coloured(CABINET, RED)},
        success=True,
        subtask_ends=[1],
    )
    path = tmp_path / "demos.h5"
    write_demos(path, [demo], env_info={"env_id": "none"}, versions={})
    (read,) = read_demos(path)
    assert read.meshes["cabinet"].joint is None
    joint = read.meshes["drawer"].joint
    assert joint is not None and (joint.parent, joint.kind, joint.limits) == ("cabinet", "prismatic", (0.0, 0.2))


def _drawer_scene(tmp_path, opening: float, size: float = 1.0):
    """(frame, truth, robot, task): the cabinet yawed on the table, its drawer `opening` out, both
    painted one colour that neither model has, both `size` times their models; the camera in
    front, a robot out of the way."""
    from foci_perception.registration.scale import scaled_mesh

    urdf = tmp_path / "post.urdf"
    urdf.write_text(_URDF)
    cabinet = Pose.from_rt(axis_angle_to_matrix(np.array([0.0, 0.0, -2.0])), [-0.05, 0.25, 0.0])
    objects = {
        "table": (_box((0.8, 0.8, 0.01), (0.0, 0.0, -0.01)), Pose(), (160, 120, 80)),
        "robot": (_box((0.02, 0.02, 0.1)), Pose.from_rt(None, [-0.6, -0.5, 0.1]), (90, 90, 90)),
        "cabinet": (scaled_mesh(CABINET, size), cabinet, PAINT),
        "drawer": (scaled_mesh(DRAWER, size), cabinet @ SLIDE.scaled(size).child_in_parent(opening), PAINT),
    }
    camera = look_at_camera([0.45, -0.3, 0.55], [-0.05, 0.2, 0.1], 200, 150, np.radians(55))
    frame, truth = _frame(objects, camera)
    pull = SubtaskSpec(InteractionKind.OOI, "drawer", "cabinet", "pull the drawer open", "open")
    task = TaskSpec("drawer", "test", "none", "", (pull,), ("drawer", "cabinet"), jointed=("drawer",))
    robot = RobotState(np.array([0.0]), Pose.from_rt(None, [0.0, 0.0, 1.0]), False, {"urdf": urdf}, Pose())
    return frame, truth, robot, task


@pytest.mark.parametrize("opening", [0.0, 0.08])
def test_a_drawer_and_its_cabinet_painted_alike_are_cut_apart_by_their_joint(tmp_path, opening):
    from foci_perception.grounding.model_search import ModelSearchGrounding

    frame, truth, robot, task = _drawer_scene(tmp_path, opening)
    tree = cKDTree(frame.points)
    models = {"cabinet": _coloured(CABINET, RED), "drawer": _coloured(DRAWER, GREEN, SLIDE)}
    grounding = ModelSearchGrounding()
    grounding.begin_episode(0)
    found = grounding.ground(frame, robot, task, models)
    for name in ("cabinet", "drawer"):
        iou = _iou(found.clouds[name], truth[name], tree)
        assert iou > 0.9, f"{name} IoU {iou:.2f} at opening {opening}"
    if opening:
        return
    # the case it guards: without the joint, the two painted alike are one cluster neither model fits
    grounding.begin_episode(0)
    alone = grounding.ground(frame, robot, task, {**models, "drawer": replace(models["drawer"], joint=None)})
    assert min(_iou(alone.clouds[n], truth[n], tree) for n in ("cabinet", "drawer")) < 0.8


def test_a_larger_drawer_and_cabinet_painted_alike_are_cut_apart_where_other_sizes_are_allowed(tmp_path):
    """With `model_scales`, one cluster of a drawer flush in its cabinet fits a larger cabinet
    alone by size; the pair's fit, at the size that fits the cluster, must still be tried."""
    from foci_perception.grounding.config import ModelSearchConfig
    from foci_perception.grounding.model_search import ModelSearchGrounding

    frame, truth, robot, task = _drawer_scene(tmp_path, 0.0, size=1.12)
    tree = cKDTree(frame.points)
    models = {"cabinet": _coloured(CABINET, RED), "drawer": _coloured(DRAWER, GREEN, SLIDE)}
    grounding = ModelSearchGrounding(ModelSearchConfig(model_scales=(0.8, 1.25)))
    grounding.begin_episode(0)
    found = grounding.ground(frame, robot, task, models)
    for name in ("cabinet", "drawer"):
        iou = _iou(found.clouds[name], truth[name], tree)
        assert iou > 0.9, f"{name} IoU {iou:.2f}"


def test_a_column_seen_within_a_cabinet_is_its_drawer_not_clutter():
    """Specks of a drawer's tray seen through its cabinet's gaps stood as a column the drawer was
    pulled through (open-drawer's planning misses at 'drawer' against 'observed_0'); a column
    wholly within the cabinet's box at its estimate is not an obstacle, one reaching out of it is."""
    from foci_core.types import CollisionObject
    from foci_policies.fixtures import within_an_object

    cabinet = CollisionObject("cabinet", Pose.from_rt(axis_angle_to_matrix(np.array([0.0, 0.0, 0.5])), [0.1, 0.3, 0.0]))
    cabinet.mesh = CABINET
    half = np.array([0.01, 0.01, 0.0125])
    inside = CollisionObject(
        "observed_0", cabinet.pose @ Pose.from_rt(None, [0.05, 0.0, 0.0125]), box_half_extents=half
    )
    reaching = CollisionObject("observed_1", cabinet.pose @ Pose.from_rt(None, [D, 0.0, 0.0125]), box_half_extents=half)
    table = CollisionObject("table", inside.pose, box_half_extents=half)
    assert within_an_object(inside, [cabinet])
    assert not within_an_object(reaching, [cabinet])
    assert not within_an_object(table, [cabinet])
    assert not within_an_object(inside, [])


# ---------------------------------------------------------------------------------- rendered scenes
JOINTED_TASKS = ["open-drawer", "turn-tap", "crank-turn"]  # drawer-put has open-drawer's slide


@pytest.mark.sim
def test_the_simulators_joints_put_each_link_where_it_is():
    """At reset, each jointed object's model pose relative to its parent's is the joint's at
    some value in its range: the joint is read in the frames the models are given in."""
    from foci_core.plugins.registry import get_registry
    from tests.conftest import simulator_or_skip

    simulator = simulator_or_skip(JOINTED_TASKS)
    registry = get_registry()
    for task_name in JOINTED_TASKS:
        task = registry.task(task_name).spec
        obs = simulator.reset(task, 3)
        joints = {n: simulator.object_mesh(n).joint for n in task.objects if n not in task.markers}
        assert any(j is not None for j in joints.values()), task_name
        for name, joint in joints.items():
            if joint is None:
                continue
            relative = obs.object_poses[joint.parent].inv() @ obs.object_poses[name]
            values = np.linspace(*joint.span(), 4001)
            off = [np.abs((joint.child_in_parent(v).inv() @ relative).matrix - np.eye(4)).max() for v in values]
            assert min(off) < 2e-3, f"{task_name}: {name} on {joint.parent} is {min(off):.4f} off its joint"


@pytest.fixture(scope="module")
def repainted():
    from foci_maniskill.config import ManiSkillConfig
    from foci_maniskill.simulator import ManiSkillSimulator
    from tests.conftest import simulator_or_skip

    simulator_or_skip(["open-drawer", "turn-tap"])
    sim = ManiSkillSimulator(ManiSkillConfig(perturbations={"object_colour": True}))
    yield sim
    sim.close()


@pytest.mark.sim
@pytest.mark.parametrize("task_name", ["open-drawer", "turn-tap"])
def test_rendered_articulated_objects_repainted_are_cut_apart(repainted, task_name):
    from tests.test_grounding_model_search import rendered_and_found

    for _ in rendered_and_found(repainted, task_name):
        pass  # each object's IoU is checked as each seed is found
