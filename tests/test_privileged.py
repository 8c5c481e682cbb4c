"""The guard on privileged simulator state, and obstacles read off a scene cloud."""

from __future__ import annotations

import numpy as np
import pytest

from foci_core.geometry.se3 import Pose
from foci_core.parts.privileged import (
    GuardedPoses,
    GuardedSimulator,
    PrivilegedAccessError,
    counting_reads,
    granted,
    guard_demo,
    guard_observation,
    privileged,
)
from foci_core.types import Observation


def _observation() -> Observation:
    return Observation(
        step=0,
        clouds={"cube": np.zeros((20, 3))},
        camera=None,
        tcp_pose=Pose(),
        gripper_closed=False,
        qpos=np.zeros(7),
        object_poses={"cube": Pose()},
    )


class _Sim:
    env = "the backend itself"

    def reset(self, task, seed):
        return _observation()

    def object_poses(self):
        return {"cube": Pose()}

    def collision_objects(self):
        return []

    def success(self):
        return True

    def qpos(self):
        return np.zeros(7)


def test_guarded_poses_refuse_reads_outside_a_privileged_block_and_count_those_inside():
    poses = GuardedPoses({"cube": Pose()}, "observation.object_poses")
    with pytest.raises(PrivilegedAccessError, match="observation.object_poses"):
        poses["cube"]
    with pytest.raises(PrivilegedAccessError):
        list(poses.items())
    with pytest.raises(PrivilegedAccessError):
        _ = "cube" in poses
    with counting_reads() as reads:
        with privileged("scoring"):
            assert poses["cube"].translation.tolist() == [0, 0, 0]
        with pytest.raises(PrivilegedAccessError, match="'gt-pose' was not granted"):
            with privileged("gt-pose"):  # an upper-bound reason is open only where it is granted
                pass
        with granted({"gt-pose"}), privileged("gt-pose"):
            assert "cube" in poses
    assert reads == {"scoring": 1, "gt-pose": 1}
    with pytest.raises(ValueError, match="unknown reason"):
        with privileged("because"):
            pass


def test_guarded_simulator_hides_true_state_and_the_backend():
    sim = GuardedSimulator(_Sim())
    observation = sim.reset(None, 0)
    assert len(observation.clouds["cube"]) == 20  # what the camera sees is open
    assert sim.qpos().shape == (7,)
    for read in (lambda: observation.object_poses["cube"], sim.object_poses, sim.collision_objects, sim.success):
        with pytest.raises(PrivilegedAccessError):
            read()
    with pytest.raises(AttributeError, match="not available to a policy"):
        _ = sim.env
    with counting_reads() as reads, privileged("failure-label"):
        assert sim.success()
    assert reads == {"failure-label": 1}


def test_guarded_demo_keeps_recorded_tracks_behind_the_guard():
    from foci_core.types import Demo

    demo = Demo(
        task="t",
        seed=0,
        tcp_poses=Pose.identity((3,)),
        gripper_closed=np.zeros(3, bool),
        qpos=np.zeros((3, 7)),
        object_poses={"cube": Pose.identity((3,))},
        subtask_ends=[2],
        observations={0: _observation()},
        success=True,
    )
    guarded = guard_demo(demo)
    with pytest.raises(PrivilegedAccessError):
        guarded.object_poses["cube"]
    with pytest.raises(PrivilegedAccessError):
        guarded.observations[0].object_poses["cube"]
    assert guarded.tcp_poses is demo.tcp_poses  # proprioception is open
    assert guard_observation(guarded.observations[0]) is guarded.observations[0]


def _box_points(centre, half, step=0.004):
    """Points on the faces of an axis-aligned box that a camera above the table would see."""
    xs = np.arange(-half[0], half[0] + 1e-9, step)
    ys = np.arange(-half[1], half[1] + 1e-9, step)
    zs = np.arange(-half[2], half[2] + 1e-9, step)
    top = np.array([[x, y, half[2]] for x in xs for y in ys])
    side = np.array([[half[0], y, z] for y in ys for z in zs])
    return np.concatenate([top, side]) + centre


def test_observed_obstacles_find_the_table_where_it_is_and_cover_a_box_on_it():
    from foci_core.perception.obstacles import TABLE, observed_obstacles

    rng = np.random.default_rng(0)
    height = 0.043  # the table, raised: found from the points, not told
    xy = rng.uniform([-0.4, -0.4], [0.4, 0.4], size=(20000, 2))
    table = np.column_stack([xy, height + rng.normal(0, 0.0005, len(xy))])
    box_centre, box_half = np.array([0.1, 0.05, height + 0.03]), np.array([0.03, 0.02, 0.03])
    cloud = np.concatenate([table, _box_points(box_centre, box_half)])
    obstacles = observed_obstacles(cloud, Pose.from_rt(None, [-0.6, 0.0, 0.0]))
    slab = next(o for o in obstacles if o.name == TABLE)
    top = slab.pose.translation + slab.pose.rotation @ [0, 0, slab.box_half_extents[2]]
    assert abs(top[2] - height) < 0.002
    boxes = [o for o in obstacles if o.name != TABLE]
    assert 1 <= len(boxes) <= 12  # a few merged columns, not one per cell

    def covered(point):
        return any(
            np.all(np.abs((np.linalg.inv(b.pose.matrix) @ np.r_[point, 1])[:3]) <= b.box_half_extents + 1e-6)
            for b in boxes
        )

    assert covered(box_centre)  # the box's inside, unseen, is filled from its top down
    assert covered(box_centre + [0.02, 0.015, 0.025])
    assert not covered(box_centre + [0.0, 0.1, 0.0])  # free table stays free
    assert not covered([-0.2, -0.2, height + 0.02])
