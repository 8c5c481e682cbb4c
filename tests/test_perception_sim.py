"""Registration on scenes rendered by the ManiSkill simulator's front camera recovers the true
object poses; canonical clouds from rendered views agree with the object's mesh.

Needs the simulator plugin and a Vulkan device; skipped with the reason otherwise.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from foci_core.geometry.symmetry import pose_error
from foci_core.perception.canonical import canonicalize
from foci_core.perception.pointcloud import sample_surface
from foci_perception.symmetry_detect import detect_symmetry
from tests.conftest import simulator_or_skip

pytestmark = [pytest.mark.sim, pytest.mark.slow]

# Objects whose rendered view holds enough geometry to pin the pose down (the task's own
# symmetry declarations, and the geometric symmetry of the mesh, fold what it cannot).
CASES = [("pull-cube-tool", "tool"), ("peg-insertion", "box"), ("peg-insertion", "peg")]
SEEDS = (0, 1)


@pytest.fixture(scope="module")
def simulator():
    return simulator_or_skip(sorted({t for t, _ in CASES} | {"plug-charger"}))


@pytest.mark.parametrize("task_name,obj", CASES)
def test_registration_recovers_rendered_poses(simulator, task_name, obj):
    from foci_core.plugins.registry import get_registry

    registry = get_registry()
    task = registry.task(task_name).spec
    estimator = registry.build("pose_estimator", "registration")
    for seed in SEEDS:
        obs = simulator.reset(task, seed)
        mesh = simulator.object_mesh(obj)
        assert len(obs.clouds[obj]) >= 20, f"{obj} barely visible in seed {seed}"
        est = estimator.estimate(obs, obj, mesh)
        symmetry = task.symmetries.get(obj) or detect_symmetry(mesh)
        trans, rot = pose_error(est.pose, obs.object_poses[obj], symmetry)
        assert trans < 0.005, f"{task_name}/{obj} seed {seed}: {trans * 1000:.1f} mm"
        assert np.degrees(rot) < 3.0, f"{task_name}/{obj} seed {seed}: {np.degrees(rot):.1f} deg ({symmetry})"
        assert est.confidence > 0.5


def test_a_square_plate_comes_out_upright_not_a_quarter_turn_off(simulator):
    # PlugCharger's receptacle is a 10 x 10 cm plate whose outside is the same turned a quarter
    # about its normal; only its slots (a few pixels) differ. On these seeds the search refines
    # only quarter-turned poses, and without `leader_turns` the upright tie-break has no upright
    # one to choose (it is off by default: docs/perception.md says why).
    from foci_core.plugins.registry import get_registry

    registry = get_registry()
    task = registry.task("plug-charger").spec
    estimator = registry.build("pose_estimator", "registration", {"leader_turns": True})
    for seed in (1, 5, 7):
        obs = simulator.reset(task, seed)
        est = estimator.estimate(obs, "receptacle", simulator.object_mesh("receptacle"))
        trans, rot = pose_error(est.pose, obs.object_poses["receptacle"], task.symmetries["receptacle"])
        assert np.degrees(rot) < 3.0, f"receptacle seed {seed}: {np.degrees(rot):.1f} deg"
        assert trans < 0.003, f"receptacle seed {seed}: {trans * 1000:.1f} mm"


def test_canonical_rendered_cloud_lies_on_the_mesh(simulator):
    from foci_core.plugins.registry import get_registry

    task = get_registry().task("pull-cube-tool").spec
    obs = simulator.reset(task, 3)
    mesh = simulator.object_mesh("tool")
    canonical = canonicalize(obs.clouds["tool"], obs.object_poses["tool"], num_points=512, rng=np.random.default_rng(0))
    surface, _ = sample_surface(mesh, 20000, np.random.default_rng(1))
    distance, _ = cKDTree(surface).query(canonical)
    assert canonical.shape == (512, 3)
    assert np.median(distance) < 0.003  # rendered points sit on the mesh in the object's frame


def test_the_robots_own_points_are_apart_and_tell_the_boxs_turns_apart(simulator):
    """The camera's points on the robot (`Observation.robot_cloud`) are in no object's cloud nor
    the scene cloud; as occluders they let registration tell PegInsertionSide's box (a cube
    whose hole alone breaks its 24 turns) from its turns on episodes where the front camera and
    no occluder took it 90 or 180 degrees off (benchmarks/pose_estimation.py)."""
    from foci_core.plugins.registry import get_registry

    registry = get_registry()
    task = registry.task("peg-insertion").spec
    estimator = registry.build("pose_estimator", "registration")
    for seed in (10000, 10001, 10009):
        obs = simulator.reset(task, seed)
        assert obs.robot_cloud is not None and len(obs.robot_cloud) > 100
        robot = cKDTree(obs.robot_cloud)
        for cloud in [*obs.clouds.values(), obs.scene_cloud]:
            assert np.all(robot.query(cloud, k=1)[0] > 1e-6)  # no point shared
        est = estimator.estimate(obs, "box", simulator.object_mesh("box"))
        trans, rot = pose_error(est.pose, obs.object_poses["box"], None)
        assert trans < 0.005 and np.degrees(rot) < 3.0, (seed, trans, np.degrees(rot))
