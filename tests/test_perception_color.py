"""Colour-aware registration: a peg is geometrically a square prism, so only the colours of its
head and tail tell which end is which. Unit tests need no simulator; the rendered-scene tests
(marked `sim`) check the simulator's point and vertex colours and that the colour term, not
luck, gets the peg's head/tail right.
"""

from __future__ import annotations

import numpy as np
import pytest

from foci_core.geometry.se3 import Pose, axis_angle_to_matrix
from foci_core.geometry.symmetry import Symmetry, pose_error
from foci_core.types import Mesh
from foci_perception.config import RegistrationConfig
from foci_perception.registration import RegistrationEstimator
from foci_perception.registration.colour import chromaticity, classify_colors, color_palette, surface_labels
from foci_perception.registration.levels import require_open3d
from foci_perception.synthetic import look_at_camera, peg, synthetic_observation
from tests.conftest import simulator_or_skip

HEAD, TAIL = np.array([137, 67, 50], np.uint8), np.array([137, 142, 144], np.uint8)  # as rendered
# What neither geometry nor colour can tell apart on the peg: quarter turns about its long axis
# (its four sides look alike). Head/tail flips are NOT folded: they count as errors here.
QUARTER_TURNS_X = Symmetry(
    "quarter-turns-x", np.stack([axis_angle_to_matrix(np.array([k * np.pi / 2, 0.0, 0.0])) for k in range(4)])
)


def _two_colour_peg() -> Mesh:
    mesh = peg().mesh
    colors = np.where(mesh.vertices[:, :1] > 0, HEAD, TAIL).astype(np.uint8)
    return Mesh(mesh.vertices, mesh.faces, vertex_colors=colors)


def test_chromaticity_ignores_brightness():
    bright, ok = chromaticity(np.array([[200, 100, 70], [100, 50, 35]], np.uint8))
    assert ok.all()
    assert np.abs(bright[0] - bright[1]).max() < 0.05  # same hue, half the brightness (sRGB is not a pure power)
    _, ok = chromaticity(np.array([[3, 2, 2]], np.uint8))
    assert not ok[0]  # too dark to say


def test_palette_needs_two_hues():
    assert color_palette(None) is None
    assert color_palette(np.repeat(HEAD[None], 8, axis=0)) is None  # one colour tells nothing
    # brightness alone is not a second colour
    assert color_palette(np.array([HEAD, HEAD // 2], np.uint8)) is None
    palette = color_palette(np.array([HEAD, TAIL, HEAD], np.uint8))
    assert palette.shape == (2, 2)
    labels = classify_colors(np.array([HEAD, TAIL, HEAD // 2, [0, 0, 255], [1, 1, 1]], np.uint8), palette)
    assert labels[0] != labels[1] and labels[2] == labels[0]
    assert labels[3] == -1 and labels[4] == -1  # far from both colours; too dark


def test_surface_labels_follow_the_colours_along_long_faces():
    """The prism's side faces span head and tail; each point takes the colour with the most
    barycentric weight, so the split falls at the middle, not at the nearest corner."""
    mesh = _two_colour_peg()
    palette = color_palette(mesh.vertex_colors)
    raycaster = require_open3d().t.geometry.RaycastingScene()
    raycaster.add_triangles(mesh.vertices.astype(np.float32), mesh.faces.astype(np.uint32))
    x = np.linspace(-0.095, 0.095, 20)
    x = x[np.abs(x) > 0.005]
    points = np.stack([x, np.full_like(x, 0.005), np.full_like(x, 0.02)], axis=1)  # on the top face
    labels = surface_labels(raycaster, mesh, palette, points)
    head, tail = classify_colors(np.array([HEAD, TAIL]), palette)
    np.testing.assert_array_equal(labels, np.where(x > 0, head, tail))


def _colour_observation(mesh: Mesh, pose: Pose, seed: int):
    camera = look_at_camera([0.55, 0.0, 0.5], [-0.05, 0.0, 0.05], 160, 120, np.radians(55))
    rng = np.random.default_rng(seed)
    obs = synthetic_observation({"peg": (mesh, pose)}, camera, 0.001, rng)
    local = pose.inv().apply(obs.clouds["peg"])
    shade = rng.uniform(0.6, 1.0, (len(local), 1))  # uneven lighting: hue stays, brightness not
    obs.colors = {"peg": (np.where(local[:, :1] > 0, HEAD, TAIL) * shade).astype(np.uint8)}
    return obs


def test_colour_tells_head_from_tail_on_synthetic_views():
    mesh = _two_colour_peg()
    with_color = RegistrationEstimator(RegistrationConfig())
    without = RegistrationEstimator(RegistrationConfig(use_color=False))
    flipped_without = 0
    for seed, yaw in enumerate(np.radians([20.0, 75.0, 130.0, 200.0, 250.0, 320.0])):
        pose = Pose.from_rt(Pose.from_axis_angle(np.array([0.0, 0.0, yaw])).rotation, [0.02, -0.03, 0.02])
        obs = _colour_observation(mesh, pose, seed)
        est = with_color.estimate(obs, "peg", mesh)
        trans, rot = pose_error(est.pose, pose, QUARTER_TURNS_X)
        assert trans < 0.005 and np.degrees(rot) < 5.0, f"yaw {np.degrees(yaw):.0f}: {np.degrees(rot):.1f} deg"
        assert est.info["color"] > 0.9
        _, rot_without = pose_error(without.estimate(obs, "peg", mesh).pose, pose, QUARTER_TURNS_X)
        flipped_without += np.degrees(rot_without) > 90
    assert flipped_without >= 1  # geometry alone guesses; the colour term is what gets it right


def test_a_repainted_peg_gives_its_turns_as_ties_and_the_demos_rotation_picks_the_right_end():
    """Painted one colour off its model's, the peg's colours vote for neither end: the estimate
    gives the turns its shape fits as well as `ties`, the true pose among them, and the rotation
    a demo saw it in picks that one (`nearest_to_seen`). In its own colours it gives none."""
    from foci_core.geometry.symmetry import nearest_to_seen

    mesh = _two_colour_peg()
    estimator = RegistrationEstimator(RegistrationConfig())
    demo = Pose.from_axis_angle(np.array([0.0, 0.0, np.radians(40.0)])).rotation  # as a demo saw it lie
    chosen_right = 0
    for seed, yaw in enumerate(np.radians([20.0, 75.0, 115.0, 200.0])):
        pose = Pose.from_rt(Pose.from_axis_angle(np.array([0.0, 0.0, yaw])).rotation, [0.02, -0.03, 0.02])
        obs = _colour_observation(mesh, pose, seed)
        assert "ties" not in estimator.estimate(obs, "peg", mesh).info  # its colours say which end
        obs.colors = {"peg": np.tile(np.array([40, 160, 60], np.uint8), (len(obs.clouds["peg"]), 1))}
        est = estimator.estimate(obs, "peg", mesh)
        ties = [Pose(np.asarray(t)) for t in est.info["ties"]]
        errors = [np.degrees(pose_error(p, pose, QUARTER_TURNS_X)[1]) for p in [est.pose, *ties]]
        assert min(errors) < 5.0 and max(errors) > 170.0  # both ends among what fits
        picked = nearest_to_seen([est.pose, *ties], [demo])
        chosen_right += np.degrees(pose_error(picked, pose, QUARTER_TURNS_X)[1]) < 5.0
    assert chosen_right == 3  # yaw 200 lies nearer the demo's 40 turned end for end: the prior's limit (over 90 deg)


def test_without_colours_nothing_changes():
    """Callers with no colours (or a mesh without them) get exactly the geometric estimate."""
    mesh = _two_colour_peg()
    pose = Pose.from_rt(Pose.from_axis_angle(np.array([0.0, 0.0, 0.7])).rotation, [0.0, 0.02, 0.02])
    obs = _colour_observation(mesh, pose, 0)
    geometric = RegistrationEstimator(RegistrationConfig(use_color=False)).estimate(obs, "peg", mesh)
    obs.colors = None
    plain = RegistrationEstimator(RegistrationConfig()).estimate(obs, "peg", mesh)
    assert plain.pose.allclose(geometric.pose, atol=1e-12) and plain.confidence == geometric.confidence
    assert "color" not in plain.info
    obs.colors = {"peg": np.zeros((3, 3), np.uint8)}  # not aligned with the cloud: ignored
    misaligned = RegistrationEstimator(RegistrationConfig()).estimate(obs, "peg", mesh)
    assert misaligned.pose.allclose(geometric.pose, atol=1e-12)


def test_demo_file_keeps_colours(tmp_path):
    from foci_core.data.demofile import read_demos, write_demos
    from foci_core.types import CameraInfo, Demo, Observation

    mesh = _two_colour_peg()
    cloud = np.random.default_rng(0).normal(size=(5, 3))
    obs = Observation(
        step=0,
        clouds={"peg": cloud},
        camera=CameraInfo(np.eye(3), Pose(), 4, 3),
        tcp_pose=Pose(),
        gripper_closed=False,
        qpos=np.zeros(7),
        object_poses={"peg": Pose()},
        colors={"peg": np.tile(HEAD, (5, 1))},
    )
    demo = Demo(
        task="peg-insertion",
        seed=0,
        tcp_poses=Pose.identity((2,)),
        gripper_closed=np.zeros(2, bool),
        qpos=np.zeros((2, 7)),
        object_poses={"peg": Pose.identity((2,))},
        subtask_ends=[1, 1],
        observations={0: obs},
        success=True,
        meshes={"peg": mesh, "plain": peg().mesh},
        actions=np.zeros((1, 8), np.float32),
    )
    write_demos(tmp_path / "d.h5", [demo], env_info={"env_id": "PegInsertionSide-v1"}, versions={})
    back = read_demos(tmp_path / "d.h5")[0]
    np.testing.assert_array_equal(back.meshes["peg"].vertex_colors, mesh.vertex_colors)
    assert back.meshes["plain"].vertex_colors is None
    np.testing.assert_array_equal(back.observations[0].colors["peg"], obs.colors["peg"])


# ---------------------------------------------------------------------- rendered scenes
# Seeds whose geometry-only estimate has the peg reversed (0, 3) and one where it happens to be
# right (1): the colour-aware estimate must be right on all three.
PEG_SEEDS = (0, 1, 3)


@pytest.fixture(scope="module")
def simulator():
    return simulator_or_skip(["peg-insertion"])


@pytest.fixture(scope="module")
def peg_scenes(simulator):
    from foci_core.plugins.registry import get_registry

    task = get_registry().task("peg-insertion").spec
    scenes = []
    for seed in PEG_SEEDS:
        obs = simulator.reset(task, seed)
        # the peg's body frame (at its middle), not the task's head frame: these seeds were
        # chosen as ones where geometry alone mistakes the head for the tail in that frame
        scenes.append((seed, obs, simulator._body_mesh("peg"), simulator.body_poses()["peg"]))
    return scenes


@pytest.mark.sim
def test_rendered_points_and_mesh_carry_the_pegs_colours(peg_scenes):
    _, obs, mesh, body = peg_scenes[0]
    colors, cloud = obs.colors["peg"], obs.clouds["peg"]
    assert colors.dtype == np.uint8 and colors.shape == cloud.shape
    palette = color_palette(mesh.vertex_colors)
    assert palette is not None and len(palette) == 2  # red head, white tail
    head_label = classify_colors(mesh.vertex_colors[mesh.vertices[:, 0] > 0], palette)
    tail_label = classify_colors(mesh.vertex_colors[mesh.vertices[:, 0] < 0], palette)
    assert len(set(head_label)) == 1 and len(set(tail_label)) == 1 and head_label[0] != tail_label[0]
    # Point colours sit row by row with the points: the head half is seen in the head's colour.
    local = body.inv().apply(cloud)
    labels = classify_colors(colors, palette)
    assert np.mean(labels[local[:, 0] > 0.005] == head_label[0]) > 0.95
    assert np.mean(labels[local[:, 0] < -0.005] == tail_label[0]) > 0.95
    assert color_palette(np.asarray(obs.colors["box"])) is None  # the box is one colour


@pytest.mark.sim
def test_colour_gets_the_rendered_pegs_head_and_tail_right(peg_scenes):
    from foci_core.plugins.registry import get_registry

    registry = get_registry()
    with_color = registry.build("pose_estimator", "registration")
    # Geometry alone, as its search finds it: the upright turns would add the reversed pose of a
    # fit lying upside down, and which of two equal fits then wins is a toss, not a reading.
    without = registry.build("pose_estimator", "registration", {"use_color": False, "upright_turns": False})
    reversed_without = []
    for seed, obs, mesh, truth in peg_scenes:
        est = with_color.estimate(obs, "peg", mesh)
        trans, rot = pose_error(est.pose, truth, QUARTER_TURNS_X)
        assert trans < 0.005, f"seed {seed}: {trans * 1000:.1f} mm"
        assert np.degrees(rot) < 5.0, f"seed {seed}: {np.degrees(rot):.1f} deg (head/tail not folded)"
        assert est.confidence > 0.5
        _, rot_without = pose_error(without.estimate(obs, "peg", mesh).pose, truth, QUARTER_TURNS_X)
        if np.degrees(rot_without) > 90:
            reversed_without.append(seed)
    assert reversed_without, "geometry alone got every head/tail right: these seeds prove nothing"
