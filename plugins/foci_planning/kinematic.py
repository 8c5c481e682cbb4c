"""What the `fcl-rrt` and `straight` motion planners share (`KinematicPlanner`).

Both solve IK with `RobotKinematics` (any robot a `RobotDescription` names; ManiSkill's Panda by
default), track Cartesian waypoints the same way and time-parameterise with TOPP-RA. Every query
ends in a `PlanResult`: success with a trajectory at the controller's rate, or a typed
`PlanFailure` (`typed_outcome`). Poses are world-frame poses of the robot's own TCP frame
(`panda_hand_tcp`, Fetch's `gripper_link`); the caller maps canonical TCP goals through
`Embodiment.to_robot` first. Randomness (IK restarts, RRT samples) comes from one Generator
seeded by `config.seed`, so a planner built with the same seed and asked the same queries in the
same order returns the same trajectories; `begin_episode(seed)` restarts it from (config.seed,
seed), so an episode's plans do not depend on the episodes before.
"""

from __future__ import annotations

import functools
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from foci_core.errors import FociError, PluginError
from foci_core.geometry.se3 import Pose
from foci_core.parts.interfaces import MotionPlanner
from foci_core.robot.descriptions import panda_description
from foci_core.robot.kinematics import IKSettings, RobotKinematics
from foci_core.running import stopwatch
from foci_core.types import JointTrajectory, PlanFailure, PlanResult, RobotDescription

from .config import KinematicsConfig
from .timing import stop_at_corners_retime, toppra_retime

LIMIT_SLACK = 1e-3  # simulators report joints a hair past their limits


def _panda_with(files: dict) -> RobotDescription:
    unknown = set(files) - {"urdf", "srdf"}
    if unknown:
        raise PluginError(f"robot files may name 'urdf' and 'srdf', not {sorted(unknown)}")
    d = panda_description()
    return replace(d, **{k: Path(v) for k, v in files.items()})


class Refusal(Exception):
    """A query refused (an unusable start, a start in collision, waypoints it cannot track,
    `followed` of them reached): the planner's method returns it, by `typed_outcome`, as the
    failure it names."""

    def __init__(self, failure: PlanFailure, message: str, followed: int = 0):
        super().__init__(message)
        self.failure, self.message, self.followed = failure, message, followed


def typed_outcome(method):
    """Malformed inputs (a scene object without geometry, a batch where one pose is expected)
    come back as an INVALID_INPUT failure, so policies count them as planning failures; a
    `Refusal` as the failure it names."""

    @functools.wraps(method)
    def wrapper(self, *args, **kwargs) -> PlanResult:
        t0 = time.perf_counter()
        try:
            with stopwatch.part("planning"):
                return method(self, *args, **kwargs)
        except Refusal as refused:
            return PlanResult.fail(refused.failure, refused.message, time.perf_counter() - t0, refused.followed)
        except (FociError, ValueError) as exc:
            return PlanResult.fail(PlanFailure.INVALID_INPUT, f"{type(exc).__name__}: {exc}", time.perf_counter() - t0)

    return wrapper


class KinematicPlanner(MotionPlanner):
    """What both planners share: the robot's kinematics, IK, retiming and Cartesian tracking."""

    config_class = KinematicsConfig

    def __init__(self, config: KinematicsConfig | None = None):
        super().__init__(config)
        self.kin: RobotKinematics | None = None
        self.robot: RobotDescription | None = None
        self.dt = 0.05
        self.rng = np.random.default_rng(self.config.seed)

    def begin_episode(self, seed: int) -> None:
        self.rng = np.random.default_rng([self.config.seed, int(seed)])

    # ------------------------------------------------------------------ set-up
    def setup(
        self, robot: RobotDescription | dict[str, Path] | None = None, dt: float = 0.05, base_pose: Pose | None = None
    ) -> None:
        """Load the robot: a `RobotDescription`, or ManiSkill's Panda (None, or a dict that
        replaces its "urdf" / "srdf" files)."""
        description = robot if isinstance(robot, RobotDescription) else _panda_with(robot or {})
        if dt <= 0:
            raise PluginError(f"planner time step must be > 0 s, got dt={dt}")
        if self.config.finger_opening is not None and description.finger_joints:
            description = description.with_joint_positions(
                {j: self.config.finger_opening for j in description.finger_joints}
            )
        self.robot = description
        self.dt = float(dt)
        self.kin = RobotKinematics(description, base_pose=base_pose)

    @property
    def ik_settings(self) -> IKSettings:
        return IKSettings(pos_tol=self.config.ik_position_tolerance, rot_tol=self.config.ik_rotation_tolerance)

    def _kin(self) -> RobotKinematics:
        if self.kin is None:
            self.setup()
        return self.kin

    def forward_kinematics(self, q: np.ndarray) -> Pose:
        return self._kin().fk(q)

    @stopwatch.timed("planning")
    def inverse_kinematics(self, pose: Pose, seed: np.ndarray) -> np.ndarray | None:
        return self._ik(pose, seed)

    def _ik(self, pose: Pose, seed: np.ndarray) -> np.ndarray | None:
        """One IK solution near `seed` with the configured restarts and tolerances (untimed: for
        queries timed as a whole)."""
        c = self.config
        return self._kin().ik(
            pose,
            seed,
            restarts=c.ik_restarts,
            settings=self.ik_settings,
            rng=self.rng,
        )

    # ------------------------------------------------------------------ helpers
    def _start(self, start: np.ndarray) -> np.ndarray:
        """The start clipped into the limits; a `Refusal` (INVALID_INPUT) saying why where it is
        unusable."""
        kin = self._kin()
        q = np.asarray(start, dtype=np.float64).reshape(-1)
        if q.shape != (kin.arm_dof,) or not np.all(np.isfinite(q)):
            raise Refusal(
                PlanFailure.INVALID_INPUT,
                f"start must be {kin.arm_dof} finite joint positions, got {np.asarray(start).shape}",
            )
        if np.any(q < kin.lower - LIMIT_SLACK) or np.any(q > kin.upper + LIMIT_SLACK):
            bad = int(np.argmax((q < kin.lower - LIMIT_SLACK) | (q > kin.upper + LIMIT_SLACK)))
            raise Refusal(
                PlanFailure.INVALID_INPUT,
                f"start joint {kin.joint_names[bad]}={q[bad]:.4f} is outside "
                f"[{kin.lower[bad]:.4f}, {kin.upper[bad]:.4f}]",
            )
        return np.clip(q, kin.lower, kin.upper)

    def _limits(self, tracking: bool = False) -> tuple[np.ndarray, np.ndarray]:
        kin, c = self._kin(), self.config
        v = c.tracking_velocity_scale if tracking else c.velocity_scale
        return kin.velocity_limits * v, kin.acceleration_limits * c.acceleration_scale

    def _retime(self, path: np.ndarray, path_ok=None, tracking: bool = False) -> np.ndarray:
        """TOPP-RA samples; the exact stop-at-corners profile where those fail `path_ok`."""
        vmax, amax = self._limits(tracking)
        exact = stop_at_corners_retime(path, vmax, amax, self.dt)
        try:
            samples = toppra_retime(path, vmax, amax, self.dt)
        except (ValueError, np.linalg.LinAlgError, RuntimeError):
            samples = None
        # the exact profile bounds the duration: a slower TOPP-RA result is a numerical failure
        if (
            samples is not None
            and len(samples) <= len(exact)
            and np.all(np.isfinite(samples))
            and (path_ok is None or path_ok(samples))
        ):
            return samples
        return exact

    def _trajectory(self, samples: np.ndarray, gripper_closed: bool) -> JointTrajectory:
        samples = np.asarray(samples, dtype=np.float64)
        hold = np.repeat(samples[-1:], self.config.hold_steps, axis=0)
        positions = np.concatenate([samples, hold])
        return JointTrajectory(positions, np.full(len(positions), bool(gripper_closed)), self.dt)

    def cartesian_samples(self, start_tcp: Pose, waypoints: Pose) -> Pose:
        """TCP poses from `start_tcp` through `waypoints`, interpolated in SE(3) (linear
        translation, slerp rotation) finely enough for the tracking step limits."""
        return self._samples(start_tcp, waypoints)[0]

    def _samples(self, start_tcp: Pose, waypoints: Pose) -> tuple[Pose, np.ndarray]:
        """`cartesian_samples`, and the index of the sample at which each waypoint is reached."""
        c = self.config
        anchors = [start_tcp] + [waypoints[i] for i in range(len(waypoints))]
        out, ends = [start_tcp.matrix], []
        for a, b in zip(anchors[:-1], anchors[1:]):
            dpos, dang = a.distance(b)
            n = int(
                max(1, np.ceil(float(dpos) / c.tracking_position_step), np.ceil(float(dang) / c.tracking_rotation_step))
            )
            out.extend(a.interpolate(b, np.array(k / n)).matrix for k in range(1, n + 1))
            ends.append(len(out) - 1)
        return Pose(np.stack(out)), np.asarray(ends)

    def _track_joints(self, start: np.ndarray, waypoints: Pose) -> tuple[np.ndarray, np.ndarray]:
        """IK along the interpolated waypoints, each seeded by the previous solution. Also the
        sample index at which each waypoint is reached (`_followed`). A `Refusal` where it fails."""
        kin, c = self._kin(), self.config
        if waypoints.shape == ():
            waypoints = Pose(waypoints.matrix[None])
        if len(waypoints.shape) != 1 or len(waypoints) == 0:
            raise Refusal(PlanFailure.INVALID_INPUT, f"waypoints must be a 1-D batch of poses, got {waypoints.shape}")
        poses, ends = self._samples(kin.fk(start), waypoints)
        qs = [start]
        for k in range(1, len(poses)):
            q = kin.ik(poses[k], qs[-1], restarts=0, settings=self.ik_settings)
            why = ""
            if q is None:
                # the seeded solve failed: a joint at its limit says the path leaves the arm's
                # workspace in this configuration (the Fetch's elbow on a pull towards its body)
                why = _at_limits(kin, qs[-1])
                q = kin.ik(
                    poses[k],
                    qs[-1],
                    restarts=c.ik_restarts,
                    settings=self.ik_settings,
                    rng=self.rng,
                )
                if q is None:
                    raise Refusal(
                        PlanFailure.NO_IK,
                        f"tracking sample {k}/{len(poses) - 1} has no IK solution{why}",
                        waypoints_reached(ends, k),
                    )
            jump = float(np.max(np.abs(q - qs[-1])))
            if jump > c.max_joint_jump:
                raise Refusal(
                    PlanFailure.TRACKING_DISCONTINUITY,
                    f"joint jump of {jump:.3f} rad at tracking sample {k}/{len(poses) - 1} "
                    f"(limit max_joint_jump={c.max_joint_jump}){why}",
                    waypoints_reached(ends, k),
                )
            qs.append(q)
        return np.asarray(qs), ends


def waypoints_reached(ends: np.ndarray, sample: int) -> int:
    """How many waypoints are reached (their samples `ends`) before tracking sample `sample`."""
    return int(np.count_nonzero(ends < sample))


def _at_limits(kin, q: np.ndarray, within: float = 0.02) -> str:
    """'; <joint> at its limit (<value> rad)' for each arm joint within `within` rad of a limit."""
    names = [kin.joint_names[i] for i in range(len(q)) if min(q[i] - kin.lower[i], kin.upper[i] - q[i]) < within]
    return "".join(f"; {n} at its limit ({q[kin.joint_names.index(n)]:.3f} rad)" for n in names)
