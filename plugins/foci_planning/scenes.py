"""Tabletop planning scenes laid out like ManiSkill's: the Panda's base at (-0.615, 0, 0), the
table top at z = 0. Used by the planning tests and `benchmarks/planning.py`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from foci_core.geometry.se3 import Pose
from foci_core.types import CollisionObject, PlanningScene

ROBOT_BASE = Pose.from_rt(None, [-0.615, 0.0, 0.0])
TCP_DOWN = np.diag([1.0, -1.0, -1.0])  # TCP z pointing at the table
HOME_Q = np.array([0.0, np.pi / 8, 0.0, -5 * np.pi / 8, 0.0, 3 * np.pi / 4, np.pi / 4])


def table() -> CollisionObject:
    return CollisionObject("table", Pose.from_rt(None, [0.0, 0.0, -0.5]), box_half_extents=np.array([1.2, 1.2, 0.5]))


def box(name: str, centre, half) -> CollisionObject:
    return CollisionObject(name, Pose.from_rt(None, centre), box_half_extents=np.asarray(half, float))


def down_pose(xyz, yaw: float = 0.0) -> Pose:
    c, s = np.cos(yaw), np.sin(yaw)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return Pose.from_rt(TCP_DOWN @ rz, xyz)


@dataclass
class ObstacleScene:
    """The obstacle-avoidance study: a wall stands between the source and the target object."""

    scene: PlanningScene
    start_tcp: Pose  # above the source
    goal_tcp: Pose  # above the target


def obstacle_scene(wall_height: float = 0.25) -> ObstacleScene:
    source = box("source", [0.0, -0.2, 0.02], [0.02, 0.02, 0.02])
    target = box("target", [0.0, 0.2, 0.02], [0.04, 0.04, 0.02])
    wall = box("wall", [0.0, 0.0, wall_height / 2], [0.18, 0.01, wall_height / 2])
    scene = PlanningScene([table(), source, target, wall])
    return ObstacleScene(scene, down_pose([0.0, -0.2, 0.08]), down_pose([0.0, 0.2, 0.08]))


def random_clutter(rng: np.random.Generator, count: int = 3, max_height: float = 0.1) -> PlanningScene:
    """The table and `count` boxes (2-5 cm half footprint, 4 cm to `max_height` tall) on it."""
    obstacles = [table()]
    for k in range(count):
        half = np.append(rng.uniform(0.02, 0.05, size=2), rng.uniform(0.02, max_height / 2))
        xy = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.3, 0.3)])
        obstacles.append(box(f"box{k}", [xy[0], xy[1], half[2]], half))
    return PlanningScene(obstacles)


def random_tcp_goal(rng: np.random.Generator) -> Pose:
    """A TCP pose above the table, pointing down within 30 degrees, any yaw."""
    xyz = [rng.uniform(-0.3, 0.15), rng.uniform(-0.35, 0.35), rng.uniform(0.03, 0.35)]
    tilt_axis = rng.normal(size=3)
    tilt_axis[2] = 0.0
    tilt_axis /= max(np.linalg.norm(tilt_axis), 1e-9)
    tilt = Pose.from_axis_angle(tilt_axis * rng.uniform(0, np.deg2rad(30)))
    return Pose.from_rt(tilt.rotation @ down_pose(xyz, rng.uniform(-np.pi, np.pi)).rotation, xyz)
