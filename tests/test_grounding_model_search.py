"""The `model-search` grounding: the camera alone, the robot filtered by its own model.

Fast tests on synthetic scenes ray-cast from meshes (the table plane, clusters, the colour split
of touching cubes, a whole picture with a one-link robot and look-alike distractors); simulator
tests (marked `sim`) on rendered scenes of every task, scored against the render ids.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from foci_core.geometry.se3 import Pose
from foci_core.types import CameraFrame, Mesh, RobotState, TaskSpec
from foci_perception.grounding.clusters import voxel_clusters
from foci_perception.grounding.search import (
    best_scale,
    cluster_extents,
    colour_split,
    model_cue,
    size_score,
)
from foci_perception.grounding.table import fit_plane
from foci_perception.synthetic import _box, look_at_camera, render_clouds

RED, GREEN, BLUE, WOOD = (200, 30, 25), (30, 180, 40), (30, 40, 200), (160, 120, 80)


def _coloured(mesh: Mesh, rgb) -> Mesh:
    return Mesh(mesh.vertices, mesh.faces, np.tile(np.array(rgb, np.uint8), (len(mesh.vertices), 1)))


def _cube_surface(centre, half=0.02, spacing=0.003) -> np.ndarray:
    g = np.arange(-half, half + 1e-9, spacing)
    u, v = np.meshgrid(g, g)
    faces = []
    for axis in range(3):
        for sign in (-1, 1):
            p = np.zeros((u.size, 3))
            p[:, axis] = sign * half
            p[:, (axis + 1) % 3], p[:, (axis + 2) % 3] = u.ravel(), v.ravel()
            faces.append(p)
    return np.unique(np.vstack(faces).round(6), axis=0) + np.asarray(centre)


# ---------------------------------------------------------------------------------- parts
@pytest.mark.parametrize("height", [-0.05, 0.0, 0.07])
def test_table_plane_found_at_any_height(height):
    rng = np.random.default_rng(0)
    table = np.column_stack(
        [rng.uniform(-0.5, 0.5, 20000), rng.uniform(-0.5, 0.5, 20000), height + rng.normal(0, 0.0005, 20000)]
    )
    clutter = _cube_surface([0.1, 0.0, height + 0.02])
    wall = np.column_stack([np.full(8000, 0.45), rng.uniform(-0.5, 0.5, 8000), rng.uniform(height, height + 0.5, 8000)])
    plane = fit_plane(np.vstack([table, clutter, wall]), 0.004, seed=0)
    assert plane is not None
    assert plane.normal[2] > 0.999
    assert abs(plane.offset - height) < 0.001


def test_no_plane_in_a_wall():
    rng = np.random.default_rng(1)
    wall = np.column_stack([np.zeros(5000), rng.uniform(-0.5, 0.5, 5000), rng.uniform(0, 0.5, 5000)])
    assert fit_plane(wall, 0.004) is None


def test_clusters_apart_and_together():
    a, b = _cube_surface([0.0, 0.0, 0.02]), _cube_surface([0.07, 0.0, 0.02])  # 3 cm apart
    clusters = voxel_clusters(np.vstack([a, b]), 0.01, 10)
    assert len(clusters) == 2
    assert sorted(len(c) for c in clusters) == sorted([len(a), len(b)])
    touching = _cube_surface([0.041, 0.0, 0.02])  # 1 mm apart: one cluster
    assert len(voxel_clusters(np.vstack([a, touching]), 0.01, 10)) == 1


def test_touching_cubes_split_by_their_colours():
    from foci_perception.registration.colour import chromaticity

    bottom, top = _cube_surface([0.0, 0.0, 0.02]), _cube_surface([0.005, 0.0, 0.06])
    points = np.vstack([bottom, top])
    colours = np.vstack([np.tile(GREEN, (len(bottom), 1)), np.tile(RED, (len(top), 1))]).astype(np.uint8)
    chroma, bright = chromaticity(colours)
    cube = _box((0.02, 0.02, 0.02))
    cues = {"red": model_cue(_coloured(cube, RED)), "green": model_cue(_coloured(cube, GREEN))}
    parts = colour_split(points, chroma, bright, cues, sigma=0.05)
    assert parts is not None
    assert set(parts["green"]) == set(range(len(bottom)))
    assert set(parts["red"]) == set(range(len(bottom), len(points)))
    # one colour: no split
    assert colour_split(bottom, chroma[: len(bottom)], bright[: len(bottom)], cues, sigma=0.05) is None


def test_size_cue_tells_a_cube_from_a_slab_of_its_colour():
    cube = model_cue(_box((0.02, 0.02, 0.02))).extents
    seen = _cube_surface([0.0, 0.0, 0.02])
    seen = seen[seen[:, 2] > 0.001]  # the table hides the bottom
    extents = cluster_extents(seen, seen[:, 2])
    assert size_score(extents, cube, 0.008) > 0.9
    slab = seen * [2.0, 1.0, 1.0]  # 8 x 4 x 4 cm
    assert size_score(cluster_extents(slab, slab[:, 2]), cube, 0.008) < 0.01


def test_a_piece_of_the_colour_an_object_shows_joins_it_under_tinted_light():
    """A spout cut from its column by the voxel grid joins it by the colour the column shows in
    this picture, where a tint has moved both away from the model's colour; a piece of another
    colour does not."""
    from foci_perception.grounding.model_search import ModelSearchGrounding
    from foci_perception.registration.colour import chromaticity

    column = _cube_surface([0.0, 0.0, 0.03], half=0.03)
    column = column[column[:, 2] > 0.001]
    spout = _cube_surface([0.045, 0.0, 0.05], half=0.008)
    points = np.vstack([column, spout])
    heights = points[:, 2]
    model = _coloured(_box((0.045, 0.03, 0.03), (0.015, 0.0, 0.03)), BLUE)  # column and spout, blue
    tinted = (150, 60, 190)  # blue under a warm light: off the model's colour
    grounding = ModelSearchGrounding()
    cues = {"base": grounding._cue(model)}
    column_index, spout_index = np.arange(len(column)), np.arange(len(column), len(points))
    for spout_colour, joins in [(tinted, True), (GREEN, False)]:
        colours = np.vstack([np.tile(tinted, (len(column), 1)), np.tile(spout_colour, (len(spout), 1))])
        chroma, bright = chromaticity(colours.astype(np.uint8))
        found = {"base": column_index}
        clusters = [column_index, spout_index]
        grounding._absorb(found, [1], clusters, ["base"], cues, points, heights, chroma, bright)
        assert (len(found["base"]) == len(points)) is joins, spout_colour


def test_where_sizes_are_free_a_cube_standing_proud_beats_boxes_of_other_proportions():
    """Sizes free (object_scale): a 4 cm cube measured 3.9 x 3.9 across and 4.5 high (a scene just
    reset holds it a few mm above the table) is the cube, and is fitted at the size its footprint
    shows; a 4.2 x 4.5 box 3.8 high and one 4.5 x 4.7 across and 5.7 high score below it."""
    cube = np.array([0.04, 0.04, 0.04])
    scales = (0.7, 1.3)
    proud = np.array([0.039, 0.039, 0.045])  # ascending, its height last
    low = np.array([0.038, 0.042, 0.045])  # the height first
    tall = np.array([0.045, 0.047, 0.057])
    fit = size_score(proud, cube, 0.008, scales, 0.25, exact=2)
    assert fit > 0.93
    assert size_score(low, cube, 0.008, scales, 0.25, exact=0) < 0.85 * fit
    assert size_score(tall, cube, 0.008, scales, 0.25, exact=2) < 0.85 * fit
    # the size its shape is fitted at: its footprint's, not the middle of the tolerance's box
    assert abs(best_scale(proud, cube, 0.008, scales, 0.25, exact=2) * 0.04 - 0.039) < 0.002
    assert best_scale(proud, cube, 0.008, scales, 0.25) * 0.04 > 0.0415


def test_the_colour_cue_counts_only_where_a_cluster_of_the_objects_size_shows_its_colour():
    """An object seen in its colours ranks its clusters by colour; one that no cluster of its size
    shows in its colours (repainted since its scan) gets no colour cue, so a box of another size
    that happens to be nearer its colour does not gain on it."""
    from foci_perception.grounding.model_search import _colour_cue

    sizes = np.array([[1.0, 0.9, 0.2], [1.0, 0.9, 0.2]])
    closeness = np.array([[0.9, 0.0, 1.0], [0.05, 0.2, 1.0]])  # second object: only the small box matches
    cue = _colour_cue(closeness, sizes, floor=0.5)
    assert cue[0].tolist() == pytest.approx([0.95, 0.5, 1.0])
    assert cue[1].tolist() == [1.0, 1.0, 1.0]
    scores = sizes * cue
    assert scores[1, 0] > scores[1, 1] > scores[1, 2]  # size alone decides


def test_a_short_box_is_not_a_long_peg_standing_free_but_may_be_a_part_inside_its_anchor():
    """A single view may miss an object's depth, but a free object shows most of it: a 7 cm box
    of a 20 cm peg's section is not that peg, and at 0.7 times its size scores well below it."""
    peg = np.array([0.031, 0.031, 0.205])
    short = np.array([0.032, 0.033, 0.067])
    assert size_score(peg, peg, 0.008, (0.7, 1.3), hidden=0.25) > 0.99
    assert size_score(short, peg, 0.008, hidden=0.25) < 0.1
    assert size_score(short, peg, 0.008, (0.7, 1.3), hidden=0.25) < 0.7
    assert size_score(short, peg, 0.008, (0.7, 1.3), hidden=1.0) > 0.95  # as a drawer's front in its cabinet
    assert size_score(peg * [1, 1, 0.8], peg, 0.008, hidden=0.25) > 0.9  # its far end hidden


# ---------------------------------------------------------------------------------- a whole picture
_URDF = """<?xml version="1.0"?>
<robot name="post">
  <link name="base"/>
  <link name="arm"><visual><origin xyz="0 0 0.1"/><geometry><box size="0.04 0.04 0.2"/></geometry></visual></link>
  <joint name="swing" type="revolute"><parent link="base"/><child link="arm"/>
    <axis xyz="1 0 0"/><limit lower="-1.5" upper="1.5" effort="1" velocity="1"/></joint>
</robot>
"""


def _frame(objects: dict[str, tuple[Mesh, Pose, tuple]], camera) -> tuple[CameraFrame, dict[str, np.ndarray]]:
    clouds = render_clouds({n: (m, p) for n, (m, p, _) in objects.items()}, camera, table_height=None)
    names = list(clouds)
    points = np.vstack([clouds[n] for n in names])
    colours = np.vstack([np.tile(objects[n][2], (len(clouds[n]), 1)) for n in names]).astype(np.uint8)
    truth, start = {}, 0
    for n in names:
        truth[n] = np.arange(start, start + len(clouds[n]))
        start += len(clouds[n])
    local = camera.extrinsics.inv().apply(points)
    uv = (local @ camera.intrinsics.T)[:, :2] / local[:, 2:3]
    pixels = np.floor(uv[:, ::-1]).astype(np.int32)
    return CameraFrame(points, colours, pixels, camera), truth


def _iou(found: np.ndarray, truth: np.ndarray, tree: cKDTree) -> float:
    if not len(found):
        return 0.0
    d, index = tree.query(found, k=1)
    index = np.unique(index[d < 1e-9])
    return len(np.intersect1d(index, truth)) / len(np.union1d(index, truth))


def test_whole_picture_finds_objects_and_passes_over_lookalikes(tmp_path):
    from foci_perception.grounding.model_search import ModelSearchGrounding

    urdf = tmp_path / "post.urdf"
    urdf.write_text(_URDF)
    cube = _box((0.02, 0.02, 0.02))
    swing = 0.4
    arm_pose = Pose.from_axis_angle(np.array([swing, 0.0, 0.0])) @ Pose.from_rt(None, [0.0, 0.0, 0.1])
    base = Pose.from_rt(None, [-0.25, 0.0, 0.0])
    objects = {
        "table": (_box((0.6, 0.6, 0.01), (0.0, 0.0, -0.01)), Pose(), WOOD),
        "robot": (_box((0.02, 0.02, 0.1)), base @ arm_pose, (90, 90, 90)),
        "cube_a": (cube, Pose.from_rt(None, [0.0, -0.1, 0.02]), RED),
        "cube_b": (cube, Pose.from_rt(None, [0.05, 0.12, 0.02]), GREEN),
        "blue_cube": (cube, Pose.from_rt(None, [0.12, 0.0, 0.02]), BLUE),  # same shape, other colour
        "red_slab": (_box((0.045, 0.02, 0.02)), Pose.from_rt(None, [-0.1, 0.15, 0.02]), RED),  # same colour
    }
    camera = look_at_camera([0.55, 0.0, 0.5], [-0.05, 0.0, 0.05], 320, 240, np.radians(55))
    frame, truth = _frame(objects, camera)
    task = TaskSpec(
        name="two-cubes", suite="test", env_id="none", description="", subtasks=(), objects=("cube_a", "cube_b")
    )
    robot = RobotState(np.array([swing]), Pose.from_rt(None, [0.0, 0.0, 1.0]), False, {"urdf": urdf}, base)
    grounding = ModelSearchGrounding()
    grounding.begin_episode(0)
    found = grounding.ground(frame, robot, task, {"cube_a": _coloured(cube, RED), "cube_b": _coloured(cube, GREEN)})
    tree = cKDTree(frame.points)
    assert _iou(found.clouds["cube_a"], truth["cube_a"], tree) > 0.9
    assert _iou(found.clouds["cube_b"], truth["cube_b"], tree) > 0.9
    for lookalike in ("blue_cube", "red_slab"):
        for name in ("cube_a", "cube_b"):
            assert _iou(found.clouds[name], truth[lookalike], tree) == 0.0
    assert _iou(found.robot_cloud, truth["robot"], tree) > 0.95
    assert len(found.clouds["cube_a"]) == len(found.colors["cube_a"])
    # the same-shaped clusters in other colours are close calls (half, at the colour floor), but
    # none can beat a cube's fit to its own cluster: only that one is registered
    scores = grounding.last_info["scores"]
    size_colour, shape = np.array(scores["size_colour"]), np.array(scores["shape"], dtype=float)
    for i in range(2):
        close = size_colour[i] >= 0.5 * size_colour[i].max()
        assert close.sum() >= 3, size_colour[i]  # its own cube, the other cube and the blue one
        assert np.isfinite(shape[i][close]).sum() == 1 and shape[i][np.argmax(size_colour[i])] > 0.5
    # everything not the robot's nor an object's is scene
    assert len(found.robot_cloud) + len(found.scene_cloud) + sum(map(len, found.clouds.values())) == len(frame.points)


def test_a_repainted_cube_of_another_size_is_told_from_boxes_near_its_size(tmp_path):
    """With other sizes allowed and every colour off the model's, size and colour say little: a
    4.6 cm cube scanned at 4 cm against boxes of 3.5 x 4.1 x 4.2 cm and larger. Every close call
    the assignment reaches is registered, each at the size its cluster shows."""
    from foci_perception.grounding.model_search import ModelSearchGrounding

    urdf = tmp_path / "post.urdf"
    urdf.write_text(_URDF)
    base = Pose.from_rt(None, [-0.25, 0.0, 0.0])
    boxes = {  # half extents, centre (x, y)
        "near_cube": ((0.0175, 0.0205, 0.021), (0.1, -0.12)),
        "tall_box": ((0.0205, 0.023, 0.0275), (-0.08, 0.12)),
        "post": ((0.016, 0.0165, 0.0335), (0.12, 0.1)),
        "slab": ((0.02, 0.0225, 0.027), (-0.1, -0.1)),
    }
    objects = {
        "table": (_box((0.6, 0.6, 0.01), (0.0, 0.0, -0.01)), Pose(), WOOD),
        "robot": (_box((0.02, 0.02, 0.1)), base @ Pose.from_rt(None, [0.0, 0.0, 0.1]), (90, 90, 90)),
        "cube": (_box((0.023, 0.023, 0.023)), Pose.from_rt(None, [0.02, 0.0, 0.023]), BLUE),
    }
    for name, (half, (x, y)) in boxes.items():
        objects[name] = (_box(half), Pose.from_rt(None, [x, y, half[2]]), BLUE)
    camera = look_at_camera([0.55, 0.0, 0.5], [-0.05, 0.0, 0.05], 320, 240, np.radians(55))
    frame, truth = _frame(objects, camera)
    task = TaskSpec(name="one-cube", suite="test", env_id="none", description="", subtasks=(), objects=("cube",))
    robot = RobotState(np.array([0.0]), Pose.from_rt(None, [0.0, 0.0, 1.0]), False, {"urdf": urdf}, base)
    grounding = ModelSearchGrounding(ModelSearchGrounding.config_class(model_scales=(0.7, 1.3)))
    grounding.begin_episode(0)
    found = grounding.ground(frame, robot, task, {"cube": _coloured(_box((0.02, 0.02, 0.02)), RED)})
    tree = cKDTree(frame.points)
    assert _iou(found.clouds["cube"], truth["cube"], tree) > 0.9
    assert len(grounding.last_info["scores"]["sizes"]) == 5  # each box its own cluster, all close calls


# ---------------------------------------------------------------------------------- rendered scenes
ALL_TASKS = [
    "peg-insertion",
    "plug-charger",
    "stack-cube",
    "place-sphere",
    "pull-cube-tool",
    "poke-cube",
    "stack-pyramid",
    "open-drawer",
    "turn-tap",
]


def _rendered(simulator, task, seed):
    from foci_core.parts.privileged import GT_MASKS, granted, privileged

    obs = simulator.reset(task, seed)
    if obs.frame is None:
        pytest.skip("the simulator gives no camera frame")
    with granted({GT_MASKS}), privileged(GT_MASKS):  # scoring only
        truth, robot_truth, _ = obs.frame.segmentation.read()
    robot = RobotState(
        obs.qpos, obs.tcp_pose, obs.gripper_closed, simulator.robot_description(), simulator.robot_base_pose()
    )
    models = {n: None if n in task.markers else simulator.object_mesh(n) for n in task.objects}
    return obs.frame, robot, models, truth, robot_truth


def rendered_and_found(simulator, task_name: str, seeds=(0, 1), least_iou: float = 0.8):
    """Yield (seed, found, robot's render-id points, KD-tree of the frame) of `model-search` on
    each seed's rendered reset of `task_name`, each task object's IoU checked to be `least_iou`."""
    from foci_core.plugins.registry import get_registry

    registry = get_registry()
    task = registry.task(task_name).spec
    grounding = registry.build("grounding", "model-search")
    for seed in seeds:
        frame, robot, models, truth, robot_truth = _rendered(simulator, task, seed)
        grounding.begin_episode(seed)
        found = grounding.ground(frame, robot, task, models)
        tree = cKDTree(frame.points)
        for name in task.objects:
            iou = _iou(found.clouds[name], truth[name], tree)
            assert iou >= least_iou, f"{task_name} seed {seed}: {name} IoU {iou:.2f}"
        yield seed, found, robot_truth, tree


@pytest.mark.sim
@pytest.mark.parametrize("task_name", ALL_TASKS)
def test_rendered_scenes_each_object_found(task_name):
    from tests.conftest import simulator_or_skip

    simulator = simulator_or_skip([task_name])
    for seed, found, robot_truth, tree in rendered_and_found(simulator, task_name):
        _, index = tree.query(found.robot_cloud, k=1)
        recall = len(np.intersect1d(index, robot_truth)) / len(robot_truth)
        assert recall >= 0.95, f"{task_name} seed {seed}: the self-filter took {recall:.1%} of the robot"
        assert _iou(found.robot_cloud, robot_truth, tree) > 0.9  # and little else


@pytest.mark.sim
def test_rendered_lookalike_not_taken():
    """A copy of the red cube moved across the table and painted blue (same shape, other
    colour), and one of the red cube stretched to a slab (same colour, other shape): neither is
    taken for a cube."""
    from foci_core.plugins.registry import get_registry
    from tests.conftest import simulator_or_skip

    simulator = simulator_or_skip(["stack-cube"])
    registry = get_registry()
    task = registry.task("stack-cube").spec
    frame, robot, models, truth, _ = _rendered(simulator, task, 0)
    red = frame.points[truth["cube_a"]]
    centre = red.mean(axis=0)
    free = np.array([0.15, 0.25, 0.0])  # where neither cube is (checked below)
    copy = red + free - np.array([centre[0], centre[1], 0.0]) + [0.0, 0.0, 0.0]
    slab = (red - [centre[0], centre[1], 0.0]) * [2.0, 1.0, 1.0] + [-0.1, 0.3, 0.0]
    for extra in (copy, slab):
        assert np.min(np.linalg.norm(frame.points[truth["cube_b"]][:, None, :2] - extra[None, :, :2], axis=2)) > 0.05
    blue = np.tile(np.array([30, 40, 200], np.uint8), (len(copy), 1))
    points = np.vstack([frame.points, copy, slab])
    colors = np.vstack([frame.colors, blue, frame.colors[truth["cube_a"]]])
    pixels = np.vstack([frame.pixels, frame.pixels[truth["cube_a"]], frame.pixels[truth["cube_a"]]])
    edited = CameraFrame(points, colors, pixels, frame.info)
    grounding = registry.build("grounding", "model-search")
    grounding.begin_episode(0)
    found = grounding.ground(edited, robot, task, models)
    tree = cKDTree(points)
    n = len(frame.points)
    copies = np.arange(n, n + len(copy))
    slabs = np.arange(n + len(copy), len(points))
    for name in task.objects:
        assert _iou(found.clouds[name], copies, tree) == 0.0
        assert _iou(found.clouds[name], slabs, tree) == 0.0
    assert _iou(found.clouds["cube_a"], truth["cube_a"], tree) >= 0.9


def test_held_object_carried_with_the_tcp_where_the_fingers_hide_it(tmp_path):
    from foci_perception.grounding.model_search import ModelSearchGrounding

    urdf = tmp_path / "post.urdf"
    urdf.write_text(_URDF)
    cube = _box((0.02, 0.02, 0.02))
    base = Pose.from_rt(None, [-0.5, 0.0, 0.0])  # the robot's one link stands out of view
    camera = look_at_camera([0.55, 0.0, 0.5], [-0.05, 0.0, 0.05], 320, 240, np.radians(55))
    table = (_box((0.6, 0.6, 0.01), (0.0, 0.0, -0.01)), Pose(), WOOD)
    task = TaskSpec(name="one-cube", suite="test", env_id="none", description="", subtasks=(), objects=("cube",))
    models = {"cube": _coloured(cube, RED)}
    grounding = ModelSearchGrounding()
    grounding.begin_episode(0)
    held_at = Pose.from_rt(None, [0.0, 0.0, 0.04])
    frame, _ = _frame({"table": table, "cube": (cube, Pose.from_rt(None, [0.0, 0.0, 0.02]), RED)}, camera)
    first = grounding.ground(frame, RobotState(np.zeros(1), held_at, True, {"urdf": urdf}, base), task, models)
    assert len(first.clouds["cube"]) > 50
    # lifted 10 cm and hidden: the cloud moves with the TCP
    lifted = Pose.from_rt(None, [0.0, 0.0, 0.14])
    empty, _ = _frame({"table": table}, camera)
    second = grounding.ground(empty, RobotState(np.zeros(1), lifted, True, {"urdf": urdf}, base), task, models)
    np.testing.assert_allclose(second.clouds["cube"], first.clouds["cube"] + [0.0, 0.0, 0.1], atol=1e-9)
    # opened: nothing is carried
    third = grounding.ground(empty, RobotState(np.zeros(1), lifted, False, {"urdf": urdf}, base), task, models)
    assert len(third.clouds["cube"]) == 0
    # a new episode forgets
    grounding.begin_episode(1)
    fourth = grounding.ground(empty, RobotState(np.zeros(1), lifted, True, {"urdf": urdf}, base), task, models)
    assert len(fourth.clouds["cube"]) == 0


def test_empty_picture_gives_empty_clouds(tmp_path):
    from foci_perception.grounding.model_search import ModelSearchGrounding

    urdf = tmp_path / "post.urdf"
    urdf.write_text(_URDF)
    camera = look_at_camera([0.55, 0.0, 0.5], [-0.05, 0.0, 0.05], 32, 24)
    frame = CameraFrame(np.zeros((0, 3)), np.zeros((0, 3), np.uint8), np.zeros((0, 2), np.int32), camera)
    task = TaskSpec(
        name="one-cube", suite="test", env_id="none", description="", subtasks=(), objects=("cube",), markers=()
    )
    found = ModelSearchGrounding().ground(
        frame, RobotState(np.zeros(1), Pose(), False, {"urdf": urdf}, Pose()), task, {"cube": _box((0.02, 0.02, 0.02))}
    )
    assert found.clouds["cube"].shape == (0, 3) and found.colors["cube"].shape == (0, 3)
    assert len(found.robot_cloud) == 0 and len(found.scene_cloud) == 0


def test_an_object_given_no_point_keeps_none_when_the_table_band_is_reclaimed():
    """A fit may leave an object no point; the table band's reclaim then gives it none, without
    failing the picture (turn-tap, every perturbation on, seed 210019, at c7d509e)."""
    from foci_perception.grounding.model_search import ModelSearchGrounding
    from foci_perception.registration.colour import chromaticity

    cube = _cube_surface([0.0, 0.0, 0.02])
    band = np.column_stack([np.linspace(-0.1, 0.1, 50), np.zeros(50), np.zeros(50)])
    points = np.vstack([cube, band])
    chroma, bright = chromaticity(np.tile(np.array(RED, np.uint8), (len(points), 1)))
    found = {"cube": np.arange(len(cube)), "lever": np.zeros(0, np.int64)}
    out = ModelSearchGrounding()._reclaim(
        found, np.arange(len(cube), len(points)), points, chroma, bright, np.array([0.3, 0.3])
    )
    assert len(out["lever"]) == 0 and len(out["cube"]) >= len(cube)


def test_a_held_peg_tilted_down_to_the_table_is_sized_along_its_own_axes():
    """A peg slipped 20 degrees in the fingers, its low end near the table: about the vertical
    its box holds the tilt (6 cm across where the peg is 4), so it would not be found; held at
    the TCP it is sized along its principal axes."""
    from foci_perception.grounding.search import cluster_extents, size_score

    rng = np.random.default_rng(0)
    half = np.array([0.1, 0.02, 0.017])
    local = rng.uniform(-1.0, 1.0, (4000, 3)) * half
    face = rng.integers(0, 3, len(local))
    local[np.arange(len(local)), face] = np.sign(local[np.arange(len(local)), face]) * half[face]  # on its faces
    tilt = Pose.from_axis_angle(np.array([0.0, np.radians(20.0), 0.0]))
    points = tilt.apply(local) + [0.0, 0.0, 0.045]
    heights = points[:, 2]
    assert heights.min() < 0.015  # its low end reaches the table: "standing" by the table rule
    model = np.sort(2 * half)
    upright = cluster_extents(points, heights)
    held = cluster_extents(points, heights, held=True)
    assert size_score(upright, model, 0.008) < 0.1
    assert np.allclose(held, model, atol=0.004) and size_score(held, model, 0.008) > 0.9


def test_a_plate_off_the_table_seen_in_part_is_sized_about_the_vertical():
    """A wall plate (a charger's receptacle, 10 x 10 x 2 cm) raised off the table, seen as a band
    along its diagonal (what stands in front hides two corners): its principal axes run along
    the band, and its box along them is the smaller and the wrong one (14 cm long); not held, it
    is sized about the vertical, as it stands."""
    from foci_perception.grounding.search import cluster_extents, size_score

    rng = np.random.default_rng(0)
    plate = rng.uniform([-0.01, -0.05, 0.05], [0.01, 0.05, 0.15], (3000, 3))
    seen = plate[np.abs(plate[:, 1] - (plate[:, 2] - 0.1)) < 0.03]
    heights = seen[:, 2]
    model = np.array([0.02, 0.1, 0.1])
    extents = cluster_extents(seen, heights)
    assert np.allclose(extents, model, atol=0.004) and size_score(extents, model, 0.008) > 0.9
    along = cluster_extents(seen, heights, held=True)  # in the fingers it could be tilted: its own axes
    assert along[2] > 0.13 and size_score(along, model, 0.008) < 0.1
