"""The `maniskill` simulator: resets, single-view object clouds on the meshes, experts, execution."""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.sim

EXPERT_SEEDS = {
    "stack-cube": [11],
    "place-sphere": [12],
    "stack-pyramid": [13],
    "peg-insertion": [14],
    "pull-cube-tool": [18],
    "poke-cube": [16],
    "plug-charger": [17],
    "open-drawer": [19],
    "turn-tap": [20],
}


PATH_TASKS = ["crank-turn", "drawer-put", "ring-on-hook", "either-slot", "shape-sort", "lift-peg-upright", "push-t"]
ALL_TASKS = [*EXPERT_SEEDS, *PATH_TASKS, "wipe-board"]


@pytest.fixture(scope="module")
def sim(maniskill):
    return maniskill


@pytest.fixture(scope="module")
def registry():
    from foci_core.plugins.registry import get_registry

    return get_registry()


def _spec(name):
    from foci_core.plugins.registry import get_registry

    return get_registry().task(name).spec


def _surface_check(points_obj: np.ndarray, mesh, cam_obj: np.ndarray):
    """Distance of each point to the mesh surface, and whether the camera sees it first on its ray."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(mesh.vertices.astype(np.float32)), o3d.core.Tensor(mesh.faces.astype(np.uint32))
    )
    ans = scene.compute_closest_points(o3d.core.Tensor(points_obj.astype(np.float32)))
    closest = ans["points"].numpy().astype(float)
    dist = np.linalg.norm(points_obj - closest, axis=1)
    # Seen from this one camera, each point is where the ray from the camera first meets the mesh.
    rays = points_obj - cam_obj
    length = np.linalg.norm(rays, axis=1)
    origins = np.repeat(cam_obj[None], len(points_obj), 0)
    hits = scene.cast_rays(o3d.core.Tensor(np.hstack([origins, rays / length[:, None]]).astype(np.float32)))
    # A point hidden behind another part of the mesh (first hit well before it) cannot come
    # from this view; rays just missing a rim are depth quantisation (1 mm) and count as seen.
    facing = hits["t_hit"].numpy() > length - 0.006
    return dist, facing


def _off_itself(mesh, symmetry: str) -> float:
    """How far the model's outside lands from the model under the symmetry's rotations, the
    90th percentile of its points for the worst rotation (for one about an axis, eight turns
    about it, and the flip with it). Not the farthest point: where a simulator's boxes only touch,
    faces inside the solid pass the outer_surface filter, and a turn puts them inside a bar."""
    from scipy.spatial import cKDTree

    from foci_core.geometry.se3 import axis_angle_to_matrix
    from foci_core.geometry.symmetry import get_symmetry
    from foci_core.perception.pointcloud import sample_surface
    from foci_perception.registration.model import outer_surface

    sym = get_symmetry(symmetry)
    if sym.full:
        return 0.0
    rotations = list(sym.rotations)
    if sym.axis is not None:
        turns = [axis_angle_to_matrix(sym.axis * a) for a in np.linspace(0, 2 * np.pi, 8, endpoint=False)]
        rotations = [t @ r for t in turns for r in rotations]
        if sym.flip:
            across = np.array([1.0, 0, 0]) if abs(sym.axis[0]) < 0.9 else np.array([0, 1.0, 0])
            rotations += [axis_angle_to_matrix(across * np.pi) @ r for r in rotations]
    diameter = float(np.linalg.norm(np.ptp(np.asarray(mesh.vertices), axis=0)))
    surface = sample_surface(mesh, 20000, np.random.default_rng(0))
    outside, _ = outer_surface(mesh, *surface, diameter)
    # turned, the outside must land on the model (an inner face counts)
    tree, probe = cKDTree(surface[0]), outside[:: max(len(outside) // 1500, 1)]
    return max(float(np.quantile(tree.query(probe @ np.asarray(r).T)[0], 0.9)) for r in rotations)


@pytest.mark.parametrize("task", ALL_TASKS)
def test_reset_gives_single_view_clouds_on_the_meshes(sim, task):
    spec = _spec(task)
    obs = sim.reset(spec, seed=3)
    assert set(obs.clouds) == set(spec.objects)
    assert obs.qpos.shape == (7,) and not obs.gripper_closed
    cam = obs.camera
    assert cam.intrinsics.shape == (3, 3) and cam.width == sim.config.camera.width
    cam_centre = cam.extrinsics.translation
    for name, pts in obs.clouds.items():
        assert len(pts) >= sim.config.camera.min_points, f"{task}: {name} not seen"
        if name in spec.markers:
            continue  # drawn on the table: no body, no mesh
        mesh = sim.object_mesh(name)
        pose = obs.object_poses[name]
        local = pose.inv().apply(pts)
        dist, facing = _surface_check(local, mesh, pose.inv().apply(cam_centre[None])[0])
        # depth is quantised to 1 mm by the shader; edge pixels add a little more
        assert np.quantile(dist, 0.95) < 0.004, f"{task}/{name}: points off the mesh"
        assert facing.mean() > 0.97, f"{task}/{name}: points the camera cannot see"
        # projected back through the camera, every point lands inside the image
        cam_pts = cam.extrinsics.inv().apply(pts)
        assert np.all(cam_pts[:, 2] > 0)
        uv = cam_pts[:, :2] / cam_pts[:, 2:] * np.diag(cam.intrinsics)[:2] + cam.intrinsics[:2, 2]
        assert np.all((uv > -1) & (uv < [cam.width + 1, cam.height + 1]))
        # A declared symmetry turns the model onto itself about the object's own frame: where
        # the frame is not the symmetry's centre (a post's foot) a "symmetric" estimate is off.
        symmetry = spec.symmetries.get(name)
        if symmetry:
            moved = _off_itself(mesh, symmetry)
            assert moved < 0.004, f"{task}/{name}: {symmetry} moves the model {1000 * moved:.0f} mm off itself"


def test_same_seed_same_scene(sim):
    spec = _spec("peg-insertion")  # rebuilt (reconfigured) at every reset
    a = sim.reset(spec, seed=5)
    peg_a = sim.object_mesh("peg").vertices
    sim.reset(spec, seed=6)
    peg_other = sim.object_mesh("peg").vertices
    b = sim.reset(spec, seed=5)
    for name in spec.objects:
        assert a.object_poses[name].allclose(b.object_poses[name], atol=1e-6)
    np.testing.assert_allclose(sim.object_mesh("peg").vertices, peg_a)  # the peg's size is per seed
    assert not np.allclose(np.ptp(peg_other, 0), np.ptp(peg_a, 0))
    for name in spec.objects:
        np.testing.assert_allclose(a.clouds[name], b.clouds[name])


@pytest.mark.parametrize("task", sorted(EXPERT_SEEDS))
def test_expert_succeeds_and_records_a_consistent_demo(sim, task):
    spec = _spec(task)
    for seed in EXPERT_SEEDS[task]:
        demo = sim.expert_demo(spec, seed)
        assert demo.success, f"{task} seed {seed}: {demo.meta.get('expert_failure', 'task check failed')}"
        T = demo.length
        assert demo.qpos.shape == (T, 7) and demo.gripper_closed.shape == (T,)
        assert demo.actions.shape == (T - 1, 8)
        assert all(p.shape == (T,) for p in demo.object_poses.values())
        ends = demo.subtask_ends
        assert len(ends) == len(spec.subtasks) and ends == sorted(ends) and ends[-1] < T
        for sub, t in zip(spec.subtasks, ends):
            if sub.gripper_event == "close":  # the gripper closes right after a grasp subtask ends
                assert not demo.gripper_closed[t] and demo.gripper_closed[t + 1]
            elif sub.gripper_event == "open":
                assert demo.gripper_closed[t] and not demo.gripper_closed[t + 1]
        # the first frame, each later subtask's start, and the last frame
        assert 0 in demo.observations and T - 1 in demo.observations
        assert len(demo.observations) == len(spec.subtasks) + 1
        assert set(demo.meshes) == set(spec.objects) - set(spec.markers)


def test_execute_tracks_a_joint_trajectory(sim):
    from foci_core.types import JointTrajectory

    sim.reset(_spec("stack-cube"), seed=1)
    q0 = sim.qpos()
    target = q0 + np.array([0.2, -0.1, 0.1, 0.15, 0.0, -0.1, 0.3])
    path = q0 + (target - q0) * np.linspace(0, 1, 30)[:, None]
    path = np.vstack([path, np.repeat(target[None], 15, 0)])
    rec = sim.execute(JointTrajectory(path, np.zeros(len(path), bool), sim.dt))
    assert rec["qpos"].shape == (len(path), 7)
    np.testing.assert_allclose(sim.qpos(), target, atol=0.02)
    from foci_maniskill.motion import expert_planner

    tcp_expected = expert_planner(sim).forward_kinematics(sim.qpos())
    np.testing.assert_allclose(sim.tcp_pose().matrix, tcp_expected.matrix, atol=1e-4)
    sim.set_gripper(True)
    assert sim.gripper_closed()
    assert sim.env.agent.robot.get_qpos()[0, -1].item() < 0.01


def test_bad_inputs(sim, registry):
    from foci_core.errors import FociError, PluginError
    from foci_core.types import JointTrajectory

    with pytest.raises(PluginError, match="unknown task 'no-such-task'; available: .*stack-cube"):
        registry.task("no-such-task")
    sim.reset(_spec("stack-cube"), seed=0)
    with pytest.raises(FociError, match=r"joint trajectory must be \(K, 7\)"):
        sim.execute(JointTrajectory(np.zeros((3, 6)), np.zeros(3, bool), sim.dt))
    with pytest.raises(PluginError, match="no object 'mug'"):
        sim.object_mesh("mug")


def test_collision_objects_cover_table_and_task_objects(sim):
    sim.reset(_spec("peg-insertion"), seed=2)
    objs = {o.name: o for o in sim.collision_objects()}
    assert {"table-workspace", "peg", "box"} <= set(objs)
    assert len(objs) == len(sim.collision_objects())  # no object listed twice
    box = objs["box"]
    world = box.pose.apply(box.mesh.vertices)
    assert world[:, 2].min() > -0.01  # the box stands on the table


def test_registered_tasks(registry):
    names = set(registry.tasks)
    assert {"stack-cube", "place-sphere", "stack-pyramid", "peg-insertion"} <= names
    spec = registry.task("stack-pyramid").spec
    assert [s.kind.value for s in spec.subtasks] == ["GOI", "OOI", "GOI", "OOI"]
    assert registry.task("stack-cube").simulator == "maniskill"


def test_no_vulkan_device_names_the_fix(tmp_path):
    import os
    import subprocess
    import sys

    code = (
        "from foci_maniskill.backend import open_env\n"
        "from foci_core.errors import EnvironmentProblem\n"
        "try:\n    open_env('StackCube-v1')\n"
        "except EnvironmentProblem as e:\n    print('MSG', e)\n"
    )
    env = {
        **os.environ,
        "VK_ICD_FILENAMES": str(tmp_path / "none.json"),
        "VK_DRIVER_FILES": str(tmp_path / "none.json"),
    }
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert "MSG no Vulkan rendering device" in out.stdout and "foci doctor" in out.stdout
