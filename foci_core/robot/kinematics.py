"""Arm kinematics with Pinocchio: TCP forward kinematics, Jacobian and damped-least-squares IK.

Any robot given by a `RobotDescription` (URDF + the names of its arm joints and TCP frame):
every joint but the arm's is locked at the description's value, leaving a fixed-base arm. The
default is ManiSkill's Panda (`panda_v2.urdf`, fingers locked open), read straight from the
installed `mani_skill` package's assets (the package itself is not imported, so neither is SAPIEN).

    kin = RobotKinematics(fetch_description(), base_pose)
    kin = PandaKinematics()                 # base at the world origin
    tcp = kin.fk(q)                         # Pose of the TCP frame
    q_goal = kin.ik(tcp_goal, seed_q=q)     # (7,) array, or None

All poses are in the world frame; `base_pose` (the world pose of the URDF's root link) maps
between the world and the model's own frame.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pinocchio as pin

from foci_core.errors import EnvironmentProblem
from foci_core.geometry.se3 import Pose
from foci_core.types import RobotDescription

from .descriptions import PANDA_ACCELERATION_LIMITS, maniskill_robot_dir, panda_description  # noqa: F401

ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
TCP_FRAME = "panda_hand_tcp"
# A continuous joint (Fetch's roll joints) is modelled as revolute over two turns: one angle per
# joint keeps q a plain vector, and the simulator's unbounded joints stay inside these.
CONTINUOUS_LIMIT = 2 * np.pi


@dataclass(frozen=True)
class IKSettings:
    """One damped-least-squares IK solve: iterations, tolerances (`pos_tol` m, `rot_tol` rad),
    damping and the largest joint update (rad)."""

    max_iters: int = 150
    pos_tol: float = 1e-4
    rot_tol: float = 1e-3
    damping: float = 1e-2
    max_step: float = 0.3


DEFAULT_IK = IKSettings()


def maniskill_panda_dir() -> Path:
    """The folder of ManiSkill's Panda description, found without importing mani_skill."""
    return maniskill_robot_dir("panda")


def default_panda_paths() -> dict[str, Path]:
    """{"urdf": ..., "srdf": ...} of ManiSkill's panda_v2 description."""
    d = panda_description()
    if d.srdf is None:
        raise EnvironmentProblem(f"ManiSkill's panda description has no SRDF beside {d.urdf}")
    return {"urdf": d.urdf, "srdf": d.srdf}


def urdf_xml(urdf_path: Path) -> str:
    """The URDF's text with continuous joints as revolute ones (limits +-CONTINUOUS_LIMIT)."""
    root = ET.parse(urdf_path).getroot()
    for joint in root.iter("joint"):
        if joint.get("type") != "continuous":
            continue
        joint.set("type", "revolute")
        limit = joint.find("limit")
        if limit is None:
            limit = ET.SubElement(joint, "limit", effort="0", velocity="1")
        limit.set("lower", repr(-CONTINUOUS_LIMIT))
        limit.set("upper", repr(CONTINUOUS_LIMIT))
    return ET.tostring(root, encoding="unicode")


def reduced_model(description: RobotDescription) -> tuple[pin.Model, pin.Model]:
    """(full model, model of the arm joints only), the others locked at their held values."""
    full = pin.buildModelFromXML(urdf_xml(description.urdf))
    missing = [n for n in description.arm_joints if not full.existJointName(n)]
    if missing:
        raise EnvironmentProblem(
            f"{description.urdf} has no joint {missing[0]!r} (arm joints of robot '{description.name}')"
        )
    held = description.held()
    q_ref = pin.neutral(full)
    lock_ids = []
    for jid in range(1, full.njoints):
        name = full.names[jid]
        if name in description.arm_joints:
            continue
        lock_ids.append(jid)
        if name in held:
            q_ref[full.joints[jid].idx_q] = held[name]
    reduced = pin.buildReducedModel(full, lock_ids, q_ref) if lock_ids else full
    # the reduced model keeps the URDF's joint order; the description's order is the arm's
    if [reduced.names[i] for i in range(1, reduced.njoints)] != list(description.arm_joints):
        raise EnvironmentProblem(
            f"robot '{description.name}': arm joints {list(description.arm_joints)} are not in the URDF's chain order"
        )
    return full, reduced


def _rotation_error(r_goal: np.ndarray, r_cur: np.ndarray) -> np.ndarray:
    """World-frame rotation vector taking r_cur to r_goal."""
    return pin.log3(r_goal @ r_cur.T)


class RobotKinematics:
    """Forward and inverse kinematics of a robot's TCP over its arm joints.

    Attributes: `arm_dof`, `joint_names`, `lower` / `upper` (joint limits, rad),
    `velocity_limits` (rad/s, from the URDF), `acceleration_limits` (rad/s^2, the description's),
    `base_pose` (world pose of the robot's root link), `model` (the reduced Pinocchio model),
    `description` (the `RobotDescription` it was built from).
    """

    stall_window = 20  # iterations after which a random IK restart that stopped improving ends

    def __init__(self, description: RobotDescription, base_pose: Pose | None = None):
        self.description = description
        self.urdf_path = Path(description.urdf)
        if not self.urdf_path.is_file():
            raise EnvironmentProblem(f"robot URDF not found: {self.urdf_path}")
        self.full_model, self.model = reduced_model(description)
        self.arm_dof = self.model.nq
        if self.model.nv != self.arm_dof:
            raise EnvironmentProblem(f"{self.urdf_path}: an arm joint has more than one degree of freedom")
        self.data = self.model.createData()
        tcp_frame = description.tcp_frame
        if not self.model.existFrame(tcp_frame):
            raise EnvironmentProblem(f"{self.urdf_path} has no frame {tcp_frame!r}")
        self.tcp_frame = tcp_frame
        self.tcp_frame_id = self.model.getFrameId(tcp_frame)
        self.joint_names = [self.model.names[i] for i in range(1, self.model.njoints)]
        self.lower = np.array(self.model.lowerPositionLimit, dtype=np.float64)
        self.upper = np.array(self.model.upperPositionLimit, dtype=np.float64)
        self.velocity_limits = np.array(self.model.velocityLimit, dtype=np.float64)
        self.acceleration_limits = np.array(description.acceleration_limits, dtype=np.float64)
        if self.acceleration_limits.shape != (self.arm_dof,):
            raise EnvironmentProblem(
                f"robot '{description.name}' gives {len(self.acceleration_limits)} "
                f"acceleration limits for {self.arm_dof} arm joints"
            )
        self.base_pose = base_pose if base_pose is not None else Pose()
        self._base_inv = self.base_pose.inv()

    def static_frames(self) -> set[str]:
        """Frames no arm joint moves (a base, a torso, a head): fixed to the root."""
        return {f.name for f in self.model.frames if f.parentJoint == 0}

    def set_base_pose(self, base_pose: Pose) -> None:
        """Place the robot's root link at `base_pose` in the world."""
        self.base_pose = base_pose
        self._base_inv = base_pose.inv()

    # ------------------------------------------------------------------ forward
    def _check_q(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=np.float64)
        if q.shape[-1] != self.arm_dof:
            raise ValueError(f"expected {self.arm_dof} arm joint positions, got shape {q.shape}")
        return q

    def _tcp_in_base(self, q: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.tcp_frame_id].homogeneous

    def fk(self, q: np.ndarray) -> Pose:
        """World TCP pose for (dof,) or (N, dof) joint positions (a single Pose or a batch of N)."""
        q = self._check_q(q)
        if q.ndim == 1:
            return Pose(self.base_pose.matrix @ self._tcp_in_base(q))
        flat = q.reshape(-1, self.arm_dof)
        mats = np.stack([self._tcp_in_base(qi) for qi in flat])
        return Pose((self.base_pose.matrix @ mats).reshape(q.shape[:-1] + (4, 4)))

    def link_poses(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """World 4x4 pose of every frame of the model at one configuration."""
        q = self._check_q(q)
        pin.framesForwardKinematics(self.model, self.data, q)
        b = self.base_pose.matrix
        return {f.name: b @ self.data.oMf[i].homogeneous for i, f in enumerate(self.model.frames)}

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """(6, dof) TCP Jacobian in the world frame: rows are linear then angular velocity."""
        q = self._check_q(q)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        j = pin.getFrameJacobian(self.model, self.data, self.tcp_frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        r = self.base_pose.rotation
        return np.vstack([r @ j[:3], r @ j[3:]])

    def within_limits(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        q = self._check_q(q)
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))

    def random_configuration(self, rng: np.random.Generator) -> np.ndarray:
        return rng.uniform(self.lower, self.upper)

    # ------------------------------------------------------------------ inverse
    def _solve_from(
        self, goal_base: np.ndarray, q0: np.ndarray, settings: IKSettings, stall_window: int = 0
    ) -> np.ndarray | None:
        """Damped least squares from q0, clamped to the joint limits; None if it does not converge.

        With `stall_window` > 0 the attempt is abandoned once the error has shrunk by less than
        5 % over that many iterations (a random restart stuck against a joint limit rarely
        recovers; giving up early leaves time for other restarts).
        """
        q = np.clip(q0, self.lower, self.upper)
        r_goal, p_goal = goal_base[:3, :3], goal_base[:3, 3]
        eye6 = np.eye(6)
        history: list[float] = []
        for it in range(settings.max_iters):
            pin.computeJointJacobians(self.model, self.data, q)
            pin.updateFramePlacements(self.model, self.data)
            cur = self.data.oMf[self.tcp_frame_id]
            err = np.concatenate([p_goal - cur.translation, _rotation_error(r_goal, cur.rotation)])
            if np.linalg.norm(err[:3]) < settings.pos_tol and np.linalg.norm(err[3:]) < settings.rot_tol:
                return q
            if stall_window:
                history.append(float(np.linalg.norm(err)))
                if it >= stall_window and history[-1] > 0.95 * history[-1 - stall_window]:
                    return None
            j = pin.getFrameJacobian(self.model, self.data, self.tcp_frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            dq = j.T @ np.linalg.solve(j @ j.T + (settings.damping**2) * eye6, err)
            step = np.max(np.abs(dq))
            if step > settings.max_step:  # keep each update inside the linearisation's validity
                dq *= settings.max_step / step
            q = np.clip(q + dq, self.lower, self.upper)
        return None

    def _attempts(
        self,
        caller: str,
        pose: Pose,
        seed_q: np.ndarray | None,
        restarts: int,
        settings: IKSettings,
        rng: np.random.Generator | int | None,
    ) -> tuple[np.ndarray, Iterator[np.ndarray | None]]:
        """The seed (the middle of the limits if `seed_q` is None) and, lazily, the solves: from
        the seed first, then from up to `restarts` random starts drawn from `rng` (a Generator or
        an int seed), each None where it does not converge."""
        if pose.shape != ():
            raise ValueError(f"{caller} takes a single pose, got batch shape {pose.shape}")
        goal_base = self._base_inv.matrix @ pose.matrix
        mid = 0.5 * (self.lower + self.upper)
        seed = mid if seed_q is None else self._check_q(seed_q).copy()

        def solves() -> Iterator[np.ndarray | None]:
            yield self._solve_from(goal_base, seed, settings)
            gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
            for _ in range(restarts):
                yield self._solve_from(
                    goal_base, gen.uniform(self.lower, self.upper), settings, stall_window=self.stall_window
                )

        return seed, solves()

    def ik(
        self,
        pose: Pose,
        seed_q: np.ndarray | None = None,
        *,
        restarts: int = 30,
        max_solutions: int = 3,
        settings: IKSettings = DEFAULT_IK,
        rng: np.random.Generator | int | None = 0,
    ) -> np.ndarray | None:
        """Arm joint positions putting the TCP at world `pose` within the joint limits, or None.

        The first attempt starts at `seed_q` (the middle of the limits if None); when it converges
        its solution is returned, being continuous with the seed. Otherwise up to `restarts`
        random starts (drawn from `rng`, a Generator or an int seed) run until `max_solutions`
        solutions are found, and the one nearest `seed_q` (Euclidean in joint space) is returned.
        """
        seed, solves = self._attempts("ik", pose, seed_q, restarts, settings, rng)
        seeded = next(solves)
        if seeded is not None:
            return seeded
        found: list[np.ndarray] = []
        for q in solves:
            if q is not None:
                found.append(q)
                if len(found) >= max_solutions:
                    break
        if not found:
            return None
        return min(found, key=lambda s: float(np.linalg.norm(s - seed)))

    def ik_solutions(
        self,
        pose: Pose,
        seed_q: np.ndarray | None = None,
        *,
        count: int = 6,
        restarts: int = 30,
        accept=None,
        settings: IKSettings = DEFAULT_IK,
        rng: np.random.Generator | int | None = 0,
        distinct: float = 1e-2,
    ) -> list[np.ndarray]:
        """Up to `count` distinct IK solutions (the seeded one first, then by distance to the seed).

        `accept(q) -> bool` filters solutions (e.g. collision-free ones) as they are found, so
        restarts continue until `count` acceptable ones exist or `restarts` are used up.
        Solutions closer than `distinct` (max-norm, rad) to a kept one are dropped.
        """
        seed, solves = self._attempts("ik_solutions", pose, seed_q, restarts, settings, rng)
        kept: list[np.ndarray] = []
        seeded_first = False
        for attempt, q in enumerate(solves):
            if q is None or any(np.max(np.abs(q - k)) < distinct for k in kept):
                continue
            if accept is not None and not accept(q):
                continue
            seeded_first = seeded_first or attempt == 0
            kept.append(q)
            if len(kept) >= count:
                break
        head, rest = (kept[:1], kept[1:]) if seeded_first else ([], kept)
        return head + sorted(rest, key=lambda s: float(np.linalg.norm(s - seed)))


class PandaKinematics(RobotKinematics):
    """ManiSkill's Panda (`panda_v2.urdf`, another URDF of it with `urdf_path`), fingers locked
    at `finger_opening`."""

    def __init__(
        self,
        urdf_path: str | Path | None = None,
        base_pose: Pose | None = None,
        finger_opening: float = 0.04,
        tcp_frame: str = TCP_FRAME,
    ):
        d = panda_description(finger_opening)
        if urdf_path is not None:
            d = replace(d, urdf=Path(urdf_path))
        super().__init__(replace(d, tcp_frame=tcp_frame), base_pose)
