"""Parameters of the planners (recipe keys under `planner:`). Light imports only."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from foci_core.parts.config import PlannerConfig


class KinematicsConfig(PlannerConfig):
    """Shared by every planner: IK, time parameterisation and Cartesian tracking."""

    seed: int = Field(0, description="seed of the IK restarts and of the RRT's sampling")
    ik_restarts: int = Field(30, ge=0, description="random IK restarts after the seeded attempt")
    ik_position_tolerance: float = Field(1e-4, gt=0, description="metres")
    ik_rotation_tolerance: float = Field(1e-3, gt=0, description="radians")
    finger_opening: float | None = Field(
        None,
        ge=0,
        le=0.1,
        description="finger joint position of the collision model, m "
        "(default: the robot's open hand, as its description holds it)",
    )
    velocity_scale: float = Field(0.5, gt=0, le=1, description="fraction of the URDF velocity limits")
    acceleration_scale: float = Field(0.5, gt=0, le=1, description="fraction of the robot's acceleration limits")
    tracking_velocity_scale: float = Field(
        0.25,
        gt=0,
        le=1,
        description="fraction of the velocity limits while tracking interaction waypoints (contact-rich, so slower)",
    )
    hold_steps: int = Field(
        3,
        ge=0,
        le=100,
        description="extra controller steps at the final position, so that a "
        "PD-controlled arm (one step behind its target) settles on the goal",
    )
    tracking_position_step: float = Field(0.005, gt=0, description="max TCP travel between tracking IK samples, m")
    tracking_rotation_step: float = Field(0.05, gt=0, description="max TCP rotation between tracking samples, rad")
    max_joint_jump: float = Field(0.25, gt=0, description="largest joint change allowed between tracking samples, rad")


class StraightConfig(KinematicsConfig):
    """`straight`: joint interpolation to an IK solution, no collision checking."""


class FclRrtConfig(KinematicsConfig):
    """`fcl-rrt`: RRT-Connect in joint space with FCL collision checks, shortcuts, TOPP-RA."""

    timeout_s: float = Field(5.0, gt=0, description="wall-clock budget of one RRT search")
    max_iterations: int = Field(20000, ge=1, description="RRT-Connect iterations")
    step_size: float = Field(0.3, gt=0, description="RRT extension length in joint space, rad")
    collision_resolution: float = Field(0.02, gt=0, description="joint step between checked samples of an edge, rad")
    padding: float = Field(
        0.005,
        ge=0,
        le=0.05,
        description="robot shapes grow by this much against obstacles while "
        "planning free motions, m (tracking uses the exact hulls)",
    )
    shortcut_iterations: int = Field(80, ge=0, description="random shortcut attempts on a found path")
    goal_candidates: int = Field(6, ge=1, description="collision-free IK solutions tried as the RRT goal")
    mesh_mode: Literal["mesh", "convex"] = Field(
        "mesh", description="obstacle meshes exact ('mesh', keeps holes) or as convex hulls"
    )
    embodiment: str = Field("panda", description="gripper whose geometry is collision checked")
    contact_escape: float = Field(
        0.03,
        ge=0,
        description="near a start or goal (TCP within this distance, m) the padding "
        "is dropped where it alone collides, and at a start the gripper and held object may "
        "leave contacts they already have (0: both are failures)",
    )
