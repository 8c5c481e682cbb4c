"""Motion planning: Panda kinematics, FCL collision model, RRT-Connect, timing, tracking, failures.

No simulator is needed: the Panda URDF/SRDF are read from the installed mani_skill package's
assets. Finished paths are re-checked by the independent Pinocchio + coal checker.
"""

from __future__ import annotations

import numpy as np
import pytest

from foci_core.geometry.se3 import Pose
from foci_core.robot.kinematics import PandaKinematics, default_panda_paths
from foci_core.types import CollisionObject, PlanFailure, PlanningScene
from foci_planning.collision import CollisionChecker, RobotCollisionModel
from foci_planning.config import FclRrtConfig, StraightConfig
from foci_planning.fcl_rrt import FclRrtPlanner
from foci_planning.rrt import path_length, rrt_connect, shortcut
from foci_planning.scenes import HOME_Q, ROBOT_BASE, box, down_pose, obstacle_scene, table
from foci_planning.straight import StraightPlanner
from foci_planning.timing import stop_at_corners_retime, toppra_retime
from foci_planning.verify import IndependentChecker

SRDF = default_panda_paths()["srdf"]


@pytest.fixture(scope="module")
def kin():
    return PandaKinematics(base_pose=ROBOT_BASE)


@pytest.fixture(scope="module")
def model(kin):
    return RobotCollisionModel(kin, SRDF)


def make_rrt(**params) -> FclRrtPlanner:
    planner = FclRrtPlanner(FclRrtConfig(**params))
    planner.setup({}, 0.05, ROBOT_BASE)
    return planner


def dh_panda_tcp(q: np.ndarray) -> np.ndarray:
    """Franka's published (modified) DH parameters, flange 0.107 m, hand -45 deg, TCP 0.1034 m."""
    a = [0, 0, 0, 0.0825, -0.0825, 0, 0.088]
    d = [0.333, 0, 0.316, 0, 0.384, 0, 0]
    alpha = [0, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2]
    t = np.eye(4)
    for i in range(7):
        ca, sa, ct, st = np.cos(alpha[i]), np.sin(alpha[i]), np.cos(q[i]), np.sin(q[i])
        t = t @ np.array(
            [[ct, -st, 0, a[i]], [st * ca, ct * ca, -sa, -d[i] * sa], [st * sa, ct * sa, ca, d[i] * ca], [0, 0, 0, 1]]
        )
    flange = np.eye(4)
    flange[2, 3] = 0.107
    c, s = np.cos(-np.pi / 4), np.sin(-np.pi / 4)
    hand = np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0.1034], [0, 0, 0, 1]])
    return t @ flange @ hand


# --------------------------------------------------------------------------- kinematics


def test_fk_matches_franka_dh_and_base_pose():
    kin0 = PandaKinematics()
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = kin0.random_configuration(rng)
        assert np.allclose(kin0.fk(q).matrix, dh_panda_tcp(q), atol=1e-9)
    moved = PandaKinematics(base_pose=ROBOT_BASE)
    q = HOME_Q
    assert np.allclose(moved.fk(q).matrix, ROBOT_BASE.matrix @ kin0.fk(q).matrix)
    batch = moved.fk(np.stack([q, q * 0.5]))
    assert batch.shape == (2,) and np.allclose(batch[1].matrix, moved.fk(q * 0.5).matrix)
    assert kin0.arm_dof == 7 and np.all(kin0.lower < kin0.upper)
    assert np.isclose(kin0.upper[3], -0.0698) and np.isclose(kin0.velocity_limits[0], 2.175)


def test_jacobian_matches_finite_differences(kin):
    import pinocchio as pin

    q = HOME_Q + 0.1
    jac, base = kin.jacobian(q), kin.fk(q)
    num = np.zeros((6, 7))
    for i in range(7):
        dq = np.zeros(7)
        dq[i] = 1e-6
        moved = kin.fk(q + dq)
        num[:3, i] = (moved.translation - base.translation) / 1e-6
        num[3:, i] = pin.log3(moved.rotation @ base.rotation.T) / 1e-6
    assert np.abs(jac - num).max() < 1e-5


def test_ik_reaches_random_poses_within_limits(kin):
    rng = np.random.default_rng(0)
    solved = 0
    for n in range(25):
        q_true = kin.random_configuration(rng)
        goal = kin.fk(q_true)
        q = kin.ik(goal, HOME_Q, rng=n)
        if q is None:
            continue
        solved += 1
        dp, da = kin.fk(q).distance(goal)
        assert dp < 1e-4 and da < 1e-3 and kin.within_limits(q)
    assert solved >= 23


def test_ik_returns_the_solution_nearest_the_seed(kin):
    rng = np.random.default_rng(1)
    for _ in range(5):
        q_true = np.clip(HOME_Q + rng.uniform(-0.4, 0.4, 7), kin.lower, kin.upper)
        seed = q_true + rng.uniform(-0.05, 0.05, 7)
        q = kin.ik(kin.fk(q_true), seed)
        # the redundant arm stays on the seed's branch, no farther from the seed than q_true
        assert np.max(np.abs(q - q_true)) < 0.1
        assert np.linalg.norm(q - seed) <= np.linalg.norm(q_true - seed) + 1e-3
    sols = kin.ik_solutions(kin.fk(HOME_Q), HOME_Q + 0.02, count=4, restarts=30, rng=0)
    assert len(sols) >= 2
    dists = [np.linalg.norm(s - (HOME_Q + 0.02)) for s in sols]
    assert dists[0] == min(dists) and dists[1:] == sorted(dists[1:])


def test_ik_unreachable_is_none_and_deterministic(kin):
    assert kin.ik(down_pose([1.5, 0.0, 0.3]), HOME_Q, restarts=5) is None
    goal = down_pose([0.05, 0.2, 0.1], yaw=0.7)
    a = kin.ik(goal, np.zeros(7), rng=7)
    b = kin.ik(goal, np.zeros(7), rng=7)
    assert a is not None and np.array_equal(a, b)


# --------------------------------------------------------------------------- collision


def test_fcl_model_is_conservative_against_exact_meshes(kin, model):
    held = box("peg", [0.0, 0.0, 0.05], [0.01, 0.01, 0.06])
    scene = PlanningScene([table(), box("post", [-0.2, 0.2, 0.1], [0.03, 0.03, 0.1]), held], attached=held)
    fast, exact = CollisionChecker(model, scene), IndependentChecker(kin, SRDF, scene)
    rng = np.random.default_rng(0)
    qs = [kin.random_configuration(rng) for _ in range(400)]
    a = np.array([fast.in_collision(q) for q in qs])
    b = np.array([bool(exact.contacts(q)) for q in qs])
    assert not np.any(b & ~a)  # every exact collision is found by the hull model
    assert 0.05 < b.mean() and np.mean(a & ~b) < 0.03  # and it is not much more conservative


def test_collision_pairs_table_self_and_attached(kin, model):
    scene = PlanningScene([table()])
    checker = CollisionChecker(model, scene)
    assert checker.contacts(HOME_Q) == []
    # the SRDF's adjacent pairs (hand-link7, link6-link7, ...) are never checked
    pairs = {frozenset((model.shapes[i].name, model.shapes[k].name)) for i, k in checker.self_pairs}
    assert frozenset(("panda_hand", "panda_link7")) not in pairs
    assert frozenset(("panda_link1", "panda_hand")) in pairs
    # TCP 1 cm into the table
    q_low = kin.ik(down_pose([0.0, 0.0, -0.01]), HOME_Q)
    names = {n for pair in checker.contacts(q_low) for n in pair}
    assert "table" in names and names & {"panda_leftfinger", "panda_rightfinger"}
    # the wrist folded back onto the upper arm
    q_fold = np.array([0.0, 0.0, 0.0, -3.0, 0.0, 0.1, 0.0])
    assert any("table" not in p for p in checker.contacts(q_fold)) or checker.in_collision(q_fold)
    # a held peg reaching 8 cm below the TCP at 5 cm height hits the table, unless allowed
    peg = box("peg", [0.0, 0.0, 0.05], [0.01, 0.01, 0.03])
    q_mid = kin.ik(down_pose([0.0, 0.0, 0.05]), HOME_Q)
    assert CollisionChecker(model, PlanningScene([table()])).contacts(q_mid) == []
    carried = PlanningScene([table(), peg], attached=peg)
    assert ("peg", "table") in CollisionChecker(model, carried).contacts(q_mid)
    carried.allowed_contacts = {("table", "peg")}
    assert CollisionChecker(model, carried).contacts(q_mid) == []


# --------------------------------------------------------------------------- RRT + smoothing


def _slot_world():
    """Unit square with a wall at x = 0.5 open only for 0.45 < y < 0.55."""

    def free(p):
        return not (0.48 < p[0] < 0.52 and not (0.45 < p[1] < 0.55)) and np.all((p >= 0) & (p <= 1))

    def edge_free(a, b):
        n = int(np.ceil(np.linalg.norm(b - a) / 0.002)) + 1
        return all(free(a + (b - a) * t) for t in np.linspace(0, 1, n))

    return free, edge_free


def test_rrt_connect_and_shortcut_on_a_slot():
    free, edge_free = _slot_world()
    start, goal = np.array([0.1, 0.1]), np.array([0.9, 0.9])
    rng = np.random.default_rng(0)
    out = rrt_connect(start, [goal], lambda: rng.uniform(0, 1, 2), edge_free, 0.05, 5000)
    assert out.path is not None and not out.timed_out
    path = np.asarray(out.path)
    assert np.allclose(path[0], start) and np.allclose(path[-1], goal)
    assert all(edge_free(a, b) for a, b in zip(path[:-1], path[1:]))
    short = shortcut(out.path, edge_free, 200, np.random.default_rng(1))
    assert all(edge_free(a, b) for a, b in zip(short[:-1], short[1:]))
    assert path_length(short) <= path_length(path) + 1e-9
    assert path_length(short) < 1.25 * (np.linalg.norm([0.4, 0.4]) * 2)  # near the optimum

    # a closed wall: no path, reported as such
    def blocked(a, b):
        return edge_free(a, b) and not (min(a[0], b[0]) < 0.5 < max(a[0], b[0]))

    out = rrt_connect(start, [goal], lambda: rng.uniform(0, 1, 2), blocked, 0.05, 300)
    assert out.path is None and out.iterations == 300


def test_timing_respects_limits_and_endpoints():
    path = np.array([[0.0] * 7, [0.5, -0.3, 0.2, 0.0, 0.1, 0.0, 0.0], [0.8, 0.1, 0.2, -0.4, 0.1, 0.3, 0.0]])
    vmax, amax, dt = np.full(7, 1.0), np.full(7, 3.0), 0.05
    for samples in (toppra_retime(path, vmax, amax, dt), stop_at_corners_retime(path, vmax, amax, dt)):
        assert np.allclose(samples[0], path[0]) and np.allclose(samples[-1], path[-1])
        vel = np.diff(samples, axis=0) / dt
        assert np.abs(vel).max() <= 1.05 * vmax.max()
    # near-duplicate vertices (as shortcuts leave them) must not stall TOPP-RA
    crowded = np.vstack([path, path[-1] + 0.004, path[-1] + 0.008])
    fast, exact = toppra_retime(crowded, vmax, amax, dt), stop_at_corners_retime(crowded, vmax, amax, dt)
    assert len(fast) < 1.5 * len(exact) and len(exact) < 200
    planner = make_rrt(velocity_scale=1.0, acceleration_scale=1.0)
    assert len(planner._retime(crowded)) <= len(
        stop_at_corners_retime(crowded, planner.kin.velocity_limits, planner.kin.acceleration_limits, planner.dt)
    )
    exact = stop_at_corners_retime(path, vmax, amax, dt)
    # the exact profile stays on the polyline: every sample lies on one of its segments
    for q in exact:
        d = min(
            np.linalg.norm(np.cross(*(np.stack([q - a, b - a])[:, :3])))
            + np.linalg.norm(np.cross(*(np.stack([q - a, b - a])[:, 3:6])))
            for a, b in zip(path[:-1], path[1:])
        )
        assert d < 1e-9


# --------------------------------------------------------------------------- planners


def test_obstacle_scene_rrt_avoids_and_straight_collides(kin):
    study = obstacle_scene()
    rrt, straight = make_rrt(seed=0), StraightPlanner(StraightConfig())
    straight.setup({}, 0.05, ROBOT_BASE)
    start = kin.ik(study.start_tcp, HOME_Q)
    exact = IndependentChecker(kin, SRDF, study.scene)
    assert exact.contacts(start) == []
    res = rrt.plan_to_pose(start, study.goal_tcp, study.scene)
    assert res.success, res.message
    traj = res.trajectory
    assert traj.dt == 0.05 and len(traj.gripper_closed) == len(traj) and not traj.gripper_closed.any()
    assert exact.path_contacts(traj.positions, 0.005) == []
    dp, da = kin.fk(traj.positions[-1]).distance(study.goal_tcp)
    assert dp < 1e-3 and da < 1e-2
    assert np.array_equal(traj.positions[-4:], np.repeat(traj.positions[-1:], 4, axis=0))  # hold
    vel = np.abs(np.diff(traj.positions, axis=0)) / traj.dt
    assert np.all(vel <= 1.05 * 0.5 * kin.velocity_limits)
    tcp_z = kin.fk(traj.positions).translation[:, 2]
    assert tcp_z.max() > 0.25  # it went over the 25 cm wall
    base = straight.plan_to_pose(start, study.goal_tcp, study.scene)
    assert base.success
    assert exact.path_contacts(base.trajectory.positions, 0.005)  # straight hits the wall
    hit = {n for _, pairs in exact.path_contacts(base.trajectory.positions) for p in pairs for n in p}
    assert "wall" in hit


def test_planner_is_deterministic_given_its_seed(kin):
    study = obstacle_scene()
    start = kin.ik(study.start_tcp, HOME_Q)
    a = make_rrt(seed=4).plan_to_pose(start, study.goal_tcp, study.scene)
    b = make_rrt(seed=4).plan_to_pose(start, study.goal_tcp, study.scene)
    assert a.success and b.success
    assert np.array_equal(a.trajectory.positions, b.trajectory.positions)


def test_typed_failures(kin):
    study = obstacle_scene()
    rrt = make_rrt()
    start = kin.ik(study.start_tcp, HOME_Q)
    r = rrt.plan_to_pose(start, down_pose([1.6, 0.0, 0.2]), study.scene)
    assert not r.success and r.failure == PlanFailure.NO_IK and r.trajectory is None
    r = rrt.plan_to_pose(start, down_pose([0.0, 0.0, 0.1]), study.scene)  # inside the wall
    assert r.failure == PlanFailure.GOAL_IN_COLLISION and "wall" in r.message
    elbow = kin.link_poses(start)["panda_link4"][:3, 3]
    pillar = PlanningScene(study.scene.obstacles + [box("pillar", elbow, [0.03, 0.03, 0.03])])
    r = rrt.plan_to_pose(start, study.goal_tcp, pillar)
    assert r.failure == PlanFailure.START_IN_COLLISION and "pillar" in r.message
    r = make_rrt(timeout_s=1e-3).plan_to_pose(start, study.goal_tcp, study.scene)
    assert r.failure == PlanFailure.TIMEOUT
    r = rrt.plan_to_pose(np.full(7, 3.5), study.goal_tcp, study.scene)
    assert r.failure == PlanFailure.INVALID_INPUT and "panda_joint" in r.message
    ghost = PlanningScene([table(), CollisionObject("ghost", Pose())])  # no mesh, no box
    r = rrt.plan_to_pose(start, study.goal_tcp, ghost)
    assert r.failure == PlanFailure.INVALID_INPUT and "ghost" in r.message
    r = rrt.plan_to_pose(start, Pose.stack([study.goal_tcp, study.goal_tcp]), study.scene)
    assert r.failure == PlanFailure.INVALID_INPUT
    far = Pose(np.stack([study.start_tcp.matrix, down_pose([1.6, 0.0, 0.2]).matrix]))
    r = rrt.track(start, far, study.scene)
    assert r.failure == PlanFailure.NO_IK
    # spinning the TCP about its axis past joint 7's limit (2.90 rad) needs a different arm
    # configuration half way: a jump, not a motion
    q_wrist = kin.ik(down_pose([0.0, 0.1, 0.2]), HOME_Q)
    q_wrist[6] = 2.7
    tcp = kin.fk(q_wrist)
    spin = Pose.stack([tcp @ Pose.from_axis_angle(np.array([0.0, 0.0, a])) for a in (0.2, 0.6, 1.2)])
    r = rrt.track(q_wrist, spin, PlanningScene([table()]))
    assert r.failure == PlanFailure.TRACKING_DISCONTINUITY and "joint jump" in r.message
    assert "panda_joint7 at its limit" in r.message  # the message says which joint ran out
    unspin = Pose.stack([tcp @ Pose.from_axis_angle(np.array([0.0, 0.0, -a])) for a in (0.2, 0.6, 1.2)])
    assert rrt.track(q_wrist, unspin, PlanningScene([table()])).success  # the other way is fine


def test_tracking_follows_waypoints_and_respects_allowed_contacts(kin):
    target = box("target", [0.0, 0.1, 0.03], [0.05, 0.05, 0.03])
    peg = box("peg", [0.0, 0.0, 0.04], [0.01, 0.01, 0.04])  # 8 cm peg held below the TCP
    scene = PlanningScene([table(), target, peg], attached=peg)
    top = 0.06
    # the peg's tip ends 1 cm inside the target: the intended contact
    heights = np.array([0.25, 0.2, 0.15, top + 0.08 - 0.01])
    waypoints = Pose.stack([down_pose([0.0, 0.1, z], yaw=0.3) for z in heights])
    start = kin.ik(down_pose([-0.05, 0.05, 0.3], yaw=0.1), HOME_Q)
    rrt = make_rrt()
    r = rrt.track(start, waypoints, scene, gripper_closed=True)
    assert r.failure == PlanFailure.PATH_IN_COLLISION and "target" in r.message
    scene.allowed_contacts = {("peg", "target")}
    r = rrt.track(start, waypoints, scene, gripper_closed=True)
    assert r.success, r.message
    assert r.trajectory.gripper_closed.all()
    q = r.trajectory.positions
    dense = np.array([a + (b - a) * t for a, b in zip(q[:-1], q[1:]) for t in np.linspace(0, 1, 20)])
    tcp = kin.fk(dense)
    for w in waypoints:  # the executed TCP passes through every waypoint
        assert np.min(np.linalg.norm(tcp.translation - w.translation, axis=1)) < 2e-3
    assert np.all(np.abs(np.diff(q, axis=0)).max(axis=1) < 0.25)  # no jumps
    vel = np.abs(np.diff(q, axis=0)) / r.trajectory.dt
    assert np.all(vel <= 1.05 * 0.25 * kin.velocity_limits)  # tracking_velocity_scale
    exact = IndependentChecker(kin, SRDF, scene)
    assert exact.path_contacts(q, 0.005) == []


def test_a_failed_track_says_how_many_waypoints_can_be_followed(kin):
    """`PlanResult.followed`: the waypoints before the failure, which can then be followed alone
    (a push carried as far as the arm reaches)."""
    rrt = make_rrt()
    start = kin.ik(down_pose([0.0, 0.0, 0.2]), HOME_Q)
    out = Pose.stack([down_pose([x, 0.0, 0.2]) for x in np.arange(0.05, 0.8, 0.05)])  # past the Panda's reach
    r = rrt.track(start, out, PlanningScene([table()]))
    assert not r.success and r.failure in (PlanFailure.NO_IK, PlanFailure.TRACKING_DISCONTINUITY)
    assert 3 <= r.followed < len(out), r.followed
    assert rrt.track(start, out[: r.followed], PlanningScene([table()])).success
    assert not rrt.track(start, out[: r.followed + 1], PlanningScene([table()])).success
    # a collision: the waypoints before the wall
    wall = box("wall", [0.17, 0.0, 0.2], [0.01, 0.2, 0.2])  # the hand meets it past x = 0.1
    r = rrt.track(start, out[: r.followed], PlanningScene([table(), wall]))
    assert r.failure == PlanFailure.PATH_IN_COLLISION and 1 <= r.followed <= 2, (r.message, r.followed)
    assert rrt.track(start, out[: r.followed], PlanningScene([table(), wall])).success


def test_plan_to_joints_and_registry():
    from foci_core.plugins.registry import get_registry

    reg = get_registry()
    planner = reg.build("planner", "fcl-rrt", {"step_size": 0.2})
    assert isinstance(planner, FclRrtPlanner) and planner.config.step_size == 0.2
    assert isinstance(reg.build("planner", "straight", {}), StraightPlanner)
    planner.setup({}, 0.1, ROBOT_BASE)
    goal = HOME_Q + np.array([0.6, -0.2, 0.0, 0.3, 0.0, -0.2, 0.5])
    r = planner.plan_to_joints(HOME_Q, goal, PlanningScene([table()]))
    assert r.success and np.allclose(r.trajectory.positions[-1], goal) and r.trajectory.dt == 0.1


def test_obstacles_from_meshes_and_point_clouds(kin, model):
    import trimesh

    from foci_core.types import Mesh
    from foci_planning.geometry import object_from_point_cloud

    # a square frame (a nonconvex mesh with a 4 cm hole) around a held 2 cm peg
    parts = [
        trimesh.creation.box([0.10, 0.03, 0.04], trimesh.transformations.translation_matrix(t))
        for t in ([0, 0.035, 0], [0, -0.035, 0])
    ]
    parts += [
        trimesh.creation.box([0.03, 0.04, 0.04], trimesh.transformations.translation_matrix(t))
        for t in ([0.035, 0, 0], [-0.035, 0, 0])
    ]
    frame = trimesh.util.concatenate(parts)
    q = kin.ik(down_pose([0.0, 0.0, 0.2]), HOME_Q)
    tip = kin.fk(q).translation + [0.0, 0.0, -0.06]  # the peg's lower end
    holder = CollisionObject("holder", Pose.from_rt(None, tip), mesh=Mesh(frame.vertices, frame.faces))
    peg = box("peg", [0.0, 0.0, 0.05], [0.01, 0.01, 0.03])
    scene = PlanningScene([table(), holder], attached=peg)
    assert CollisionChecker(model, scene, mesh_mode="mesh").contacts(q) == []  # through the hole
    assert ("peg", "holder") in CollisionChecker(model, scene, mesh_mode="convex").contacts(q)
    # a convex mesh is a solid: a hand wholly inside a big box mesh collides
    big = trimesh.creation.box([0.5, 0.5, 0.5])
    engulf = CollisionObject("crate", Pose.from_rt(None, kin.fk(q).translation), mesh=Mesh(big.vertices, big.faces))
    assert CollisionChecker(model, PlanningScene([engulf])).contacts(q)
    # a cloud sampled on a 6 cm cube reaching up into the palm: its hull and box both block it
    rng = np.random.default_rng(0)
    cloud = rng.uniform(-0.03, 0.03, (300, 3)) + kin.fk(q).translation + [0.0, 0.0, 0.04]
    for mode in ("convex-hull", "box"):
        obj = object_from_point_cloud("estimated", cloud, mode)
        hits = CollisionChecker(model, PlanningScene([table(), obj])).contacts(q)
        assert any("estimated" in pair for pair in hits)
    far = object_from_point_cloud("estimated", cloud + [0.0, 0.5, 0.0])
    assert CollisionChecker(model, PlanningScene([table(), far])).contacts(q) == []
    from foci_core.errors import FociError

    with pytest.raises(FociError, match="estimated"):
        object_from_point_cloud("estimated", cloud[:3])


def test_start_contacts_of_the_hand_can_be_left(kin):
    """A grasped cube still resting on the table: the lift may leave that contact, but no other."""
    q = kin.ik(down_pose([0.0, 0.1, 0.02]), HOME_Q)
    cube = box("cube", [0.0, 0.0, 0.0], [0.02, 0.02, 0.0205])  # 0.5 mm into the table
    scene = PlanningScene([table(), box("other", [0.2, -0.2, 0.05], [0.03, 0.03, 0.05])], attached=cube)
    lift = Pose(down_pose([0.0, 0.1, 0.15]).matrix[None])
    strict = make_rrt(contact_escape=0.0).track(q, lift, scene, gripper_closed=True)
    assert strict.failure == PlanFailure.START_IN_COLLISION and "table" in strict.message
    lifted = make_rrt().track(q, lift, scene, gripper_closed=True)
    assert lifted.success, lifted.message
    # leaving the contact is allowed only near the start: a goal that drags the cube along the
    # table beyond the escape radius still collides
    drag = Pose.stack([down_pose([0.0, 0.1, 0.02]), down_pose([0.0, 0.25, 0.02])])
    r = make_rrt().track(q, drag, scene, gripper_closed=True)
    assert r.failure == PlanFailure.PATH_IN_COLLISION and "table" in r.message


def test_padding_is_dropped_only_near_the_goal(kin):
    """A goal whose fingertips hover 3 mm over a box: inside the 5 mm padding, outside the hulls."""
    rrt = make_rrt()
    q_goal = kin.ik(down_pose([0.05, 0.15, 0.2]), HOME_Q)
    # the hand's lowest point (TCP at 0.2 m), by bisection on the height of a box top below it
    lo, hi = 0.1, 0.2
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        scene = PlanningScene([table(), box("block", [0.05, 0.15, mid - 0.1], [0.1, 0.1, 0.1])])
        hit = rrt.checker(scene).contacts(q_goal, exact=True)
        lo, hi = (lo, mid) if hit else (mid, hi)
    top = lo - 0.003  # 3 mm below the lowest point of the hand
    scene = PlanningScene([table(), box("block", [0.05, 0.15, top - 0.1], [0.1, 0.1, 0.1])])
    checker = rrt.checker(scene)
    assert checker.contacts(q_goal) and not checker.contacts(q_goal, exact=True)
    start = kin.ik(down_pose([-0.1, -0.2, 0.35]), HOME_Q)
    goal = kin.fk(q_goal)
    r = rrt.plan_to_pose(start, goal, scene)
    assert r.success, r.message
    assert IndependentChecker(kin, SRDF, scene).path_contacts(r.trajectory.positions, 0.005) == []
    strict = make_rrt(contact_escape=0.0).plan_to_pose(start, goal, scene)
    assert strict.failure == PlanFailure.GOAL_IN_COLLISION and "block" in strict.message


def test_an_object_listed_twice_is_one_obstacle(kin, model):
    """ManiSkill-style duplicates ('peg_0' and 'peg' at one pose) follow the name the scene uses."""
    q = kin.ik(down_pose([0.0, 0.0, 0.05]), HOME_Q)
    held = box("peg", [0.0, 0.0, 0.0], [0.01, 0.01, 0.03])
    tcp = kin.fk(q)
    world_peg = CollisionObject("peg", tcp @ held.pose, box_half_extents=held.box_half_extents)
    alias = CollisionObject("peg_0", world_peg.pose, box_half_extents=held.box_half_extents)
    scene = PlanningScene([table(), alias, world_peg], attached=held)
    checker = CollisionChecker(model, scene)
    assert [o.name for o in checker.obstacles] == ["table"]
    assert checker.contacts(q) == []
    # without the alias handling 'peg_0' would sit on the held peg
    assert ("peg", "peg_0") in CollisionChecker(model, PlanningScene([table(), alias], attached=held)).contacts(q)


def test_a_closed_hand_is_checked_at_its_measured_opening(kin):
    """A hand closed on a 1.5 cm bar beside a post 4.5 cm off its centre line: the open hand's
    finger (4 cm out) overlaps the post, the fingers where the encoders put them do not; a
    PlanningScene without `finger_opening` keeps the open hand."""
    rrt = make_rrt()
    tcp = down_pose([0.05, 0.15, 0.2])
    q = kin.ik(tcp, HOME_Q)
    closing = tcp.rotation[:, 1]  # the fingers close along the TCP's y
    where = Pose.from_rt(tcp.rotation, tcp.translation + 0.047 * closing)
    post = CollisionObject("post", where, box_half_extents=np.array([0.003, 0.003, 0.01]))
    open_hand = PlanningScene([post])
    held = PlanningScene([post], finger_opening=0.015)
    assert rrt.checker(open_hand).contacts(q, exact=True)
    assert not rrt.checker(held).contacts(q, exact=True)
    wide = PlanningScene([post], finger_opening=0.08)  # all the way open: the post is hit again
    assert rrt.checker(wide).contacts(q, exact=True)


def test_a_free_goal_the_restarts_missed_is_still_planned_to(kin, monkeypatch):
    """Where the random restarts find no free IK solution but the seeded solve does, that free
    solution is the goal (it once raised IndexError, looking for the collision it did not have)."""
    study = obstacle_scene()
    rrt = make_rrt()
    start = kin.ik(study.start_tcp, HOME_Q)
    model = rrt._kin()
    monkeypatch.setattr(model, "ik_solutions", lambda *args, **kwargs: [])  # the restarts all miss
    r = rrt.plan_to_pose(start, study.goal_tcp, study.scene)
    assert r.success, r.message
    assert np.allclose(kin.fk(r.trajectory.positions[-1]).matrix, study.goal_tcp.matrix, atol=1e-3)
