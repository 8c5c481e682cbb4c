"""Functional object frames (`TaskSpec.frames`): found on the object's model, given by the simulator."""

from __future__ import annotations

import numpy as np
import pytest

from foci_core.errors import FociError
from foci_core.geometry.frames import express_in, frame_offset
from foci_core.geometry.se3 import Pose
from foci_core.types import Mesh
from tests.box_meshes import boxes


def _box(centre, half) -> tuple[np.ndarray, np.ndarray]:
    mesh = boxes((centre, half))
    return mesh.vertices, mesh.faces


def _box_with_hole(hole_y: float, hole_z: float, inner: float = 0.02, outer: float = 0.1) -> Mesh:
    """Four slabs around a square hole along x, like ManiSkill's PegInsertionSide box."""
    parts = [
        ((0, (hole_y + inner + outer) / 2, 0), (0.05, (outer - hole_y - inner) / 2, outer)),
        ((0, (hole_y - inner - outer) / 2, 0), (0.05, (outer + hole_y - inner) / 2, outer)),
        ((0, hole_y, (hole_z + inner + outer) / 2), (0.05, inner, (outer - hole_z - inner) / 2)),
        ((0, hole_y, (hole_z - inner - outer) / 2), (0.05, inner, (outer + hole_z - inner) / 2)),
    ]
    vertices, faces = [], []
    for centre, half in parts:
        v, f = _box(centre, half)
        faces.append(f + 8 * len(vertices))
        vertices.append(v)
    return Mesh(np.concatenate(vertices), np.concatenate(faces))


@pytest.mark.parametrize("hole", [(0.0, 0.0), (0.031, -0.022), (-0.05, 0.04)])
def test_the_hole_frame_is_at_the_holes_centre(hole):
    offset = frame_offset("through-hole-x", _box_with_hole(*hole))
    assert np.allclose(offset.translation, [0.0, *hole], atol=5e-4)
    assert np.allclose(offset.rotation, np.eye(3))
    entry = frame_offset("hole-entry-x", _box_with_hole(*hole))  # the slabs span x in [-0.05, 0.05]
    assert np.allclose(entry.translation, [-0.05, *hole], atol=5e-4)
    assert np.allclose(entry.rotation, np.eye(3))


def test_a_solid_box_has_no_hole_and_unknown_kinds_are_named():
    v, f = _box((0, 0, 0), (0.05, 0.05, 0.05))
    with pytest.raises(FociError, match="no hole"):
        frame_offset("through-hole-x", Mesh(v, f))
    with pytest.raises(FociError, match="unknown object frame 'tip'; known: centre, through-hole-x, hole-entry-x, end"):
        frame_offset("tip", Mesh(v, f))


def test_end_frames_and_a_mesh_expressed_in_them():
    v, f = _box((0.01, 0.0, 0.0), (0.1, 0.02, 0.02))
    mesh = Mesh(v, f)
    head, tail = frame_offset("end+x", mesh), frame_offset("end-x", mesh)
    assert np.allclose(head.translation, [0.11, 0, 0]) and np.allclose(tail.translation, [-0.09, 0, 0])
    moved = express_in(mesh, head)
    assert np.isclose(moved.vertices[:, 0].max(), 0.0) and np.isclose(moved.vertices[:, 0].min(), -0.2)
    # a world pose of the body, and the same point through the functional frame
    body = Pose.from_rt(np.eye(3), np.array([0.3, 0.1, 0.02]))
    world = body.matrix[:3, :3] @ mesh.vertices[5] + body.translation
    via = (body @ head).matrix
    assert np.allclose(via[:3, :3] @ moved.vertices[5] + via[:3, 3], world)


def test_a_plate_seen_from_either_face_is_one_pose_in_its_centre_frame():
    """PlugCharger's receptacle: origin on its front face, slots through it. Turned front to back
    it looks the same; in its centre frame that turn is one of the box's half turns, so the
    symmetric estimate is no error, while about the face origin it was 2 cm off."""
    from foci_core.geometry.symmetry import pose_error

    v, f = _box((-0.01, 0.0, 0.0), (0.01, 0.05, 0.05))  # x from -0.02 (back) to 0 (front)
    mesh = Mesh(v, f)
    centre = frame_offset("centre", mesh)
    assert np.allclose(centre.translation, [-0.01, 0, 0]) and np.allclose(centre.rotation, np.eye(3))
    body = Pose.from_rt(np.eye(3), np.array([0.05, 0.0, 0.1]))
    half_turn_z = Pose.from_axis_angle(np.array([0.0, 0.0, np.pi]))
    # the same plate, its back where its front was: a half turn about the centre
    flipped = body @ centre @ half_turn_z @ centre.inv()
    assert np.allclose(np.sort(flipped.apply(v), axis=0), np.sort(body.apply(v), axis=0))
    t, _ = pose_error(flipped, body, "box")
    assert t > 0.019  # about the face origin the two differ by the plate's thickness
    t, r = pose_error(flipped @ centre, body @ centre, "box")
    assert t < 1e-9 and r < 1e-9


@pytest.mark.sim
def test_peg_insertions_hole_and_head_agree_with_the_simulators_own():
    """On several episodes (the hole and the peg's length drawn anew), the frames found on the
    models agree with ManiSkill's own within 1 mm (the hole's mouth: its box_hole_pose moved back
    by the box's half depth, which is the peg's half length; the peg: its body's centre), and
    the model is given in the frame its pose is."""
    from foci_core.plugins.registry import get_registry
    from tests.conftest import simulator_or_skip

    sim = simulator_or_skip(["peg-insertion"])
    task = get_registry().task("peg-insertion").spec
    holes = []
    for seed in (0, 3, 7, 11):
        sim.reset(task, seed)
        env = sim.env
        hole = env.box_hole_pose
        half_depth = float(env.peg_half_sizes[0, 0])
        mouth = (
            hole.p[0].numpy()
            - half_depth * Pose.from_pos_quat(hole.p[0].numpy(), hole.q[0].numpy(), "wxyz").rotation[:, 0]
        )
        for name, truth in (("box", mouth), ("peg", env.peg.pose.p[0].numpy())):
            found = sim.object_poses()[name]
            assert np.linalg.norm(found.translation - truth) < 1e-3, (seed, name)
            mesh = sim.object_mesh(name)
            body = sim.body_poses()[name]
            raw = sim._body_mesh(name)
            a = found.matrix[:3, :3] @ mesh.vertices.T + found.translation[:, None]
            b = body.matrix[:3, :3] @ raw.vertices.T + body.translation[:, None]
            assert np.allclose(a, b, atol=1e-6)
        holes.append((sim.body_poses()["box"].inv() @ sim.object_poses()["box"]).translation)
    assert np.ptp(np.array(holes)[:, 1:], axis=0).max() > 0.005  # the hole moved between episodes
