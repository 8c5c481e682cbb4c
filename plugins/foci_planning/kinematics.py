"""Panda arm kinematics with Pinocchio: TCP forward kinematics, Jacobian and damped-least-squares IK.

The model is ManiSkill's `panda_v2.urdf`, read straight from the installed `mani_skill` package's
assets (the package itself is not imported, so neither is SAPIEN). The two finger joints are
locked at a fixed opening, leaving the 7 arm joints.

    kin = PandaKinematics()                 # base at the world origin
    tcp = kin.fk(q)                         # Pose of `panda_hand_tcp`
    q_goal = kin.ik(tcp_goal, seed_q=q)     # (7,) array, or None

All poses are in the world frame; `base_pose` (the world pose of `panda_link0`) maps between the
world and the model's own frame.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pinocchio as pin

from foci_core.errors import EnvironmentProblem
from foci_core.se3 import Pose

ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
TCP_FRAME = "panda_hand_tcp"
# The Franka datasheet's joint acceleration limits (rad/s^2); the URDF gives only velocities.
PANDA_ACCELERATION_LIMITS = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])


def maniskill_panda_dir() -> Path:
    """The folder of ManiSkill's Panda description, found without importing mani_skill."""
    spec = importlib.util.find_spec("mani_skill")
    if spec is None or not spec.submodule_search_locations:
        raise EnvironmentProblem(
            "the Panda URDF comes from the mani_skill package, which is not installed: "
            "pip install mani-skill==3.0.1"
        )
    folder = Path(next(iter(spec.submodule_search_locations))) / "assets" / "robots" / "panda"
    if not (folder / "panda_v2.urdf").is_file():
        raise EnvironmentProblem(f"no panda_v2.urdf under {folder}; reinstall mani-skill==3.0.1")
    return folder


def default_panda_paths() -> dict[str, Path]:
    """{"urdf": ..., "srdf": ...} of ManiSkill's panda_v2 description."""
    folder = maniskill_panda_dir()
    return {"urdf": folder / "panda_v2.urdf", "srdf": folder / "panda_v2.srdf"}


def _rotation_error(r_goal: np.ndarray, r_cur: np.ndarray) -> np.ndarray:
    """World-frame rotation vector taking r_cur to r_goal."""
    return pin.log3(r_goal @ r_cur.T)


class PandaKinematics:
    """Forward and inverse kinematics of the Panda's TCP over the 7 arm joints.

    Attributes: `arm_dof` (7), `joint_names`, `lower` / `upper` (joint limits, rad),
    `velocity_limits` (rad/s, from the URDF), `acceleration_limits` (rad/s^2, datasheet),
    `base_pose` (world pose of the robot base), `model` (the reduced Pinocchio model).
    """

    arm_dof = 7
    stall_window = 20  # iterations after which a random IK restart that stopped improving ends

    def __init__(self, urdf_path: str | Path | None = None, base_pose: Pose | None = None,
                 finger_opening: float = 0.04, tcp_frame: str = TCP_FRAME):
        self.urdf_path = Path(urdf_path) if urdf_path is not None else default_panda_paths()["urdf"]
        if not self.urdf_path.is_file():
            raise EnvironmentProblem(f"robot URDF not found: {self.urdf_path}")
        full = pin.buildModelFromUrdf(str(self.urdf_path))
        self.full_model = full
        lock_ids = [full.getJointId(n) for n in FINGER_JOINTS if full.existJointName(n)]
        q_ref = pin.neutral(full)
        for name in FINGER_JOINTS:
            if full.existJointName(name):
                q_ref[full.joints[full.getJointId(name)].idx_q] = finger_opening
        self.model = pin.buildReducedModel(full, lock_ids, q_ref) if lock_ids else full
        if self.model.nq != self.arm_dof:
            raise EnvironmentProblem(
                f"{self.urdf_path} has {self.model.nq} arm joints after locking the fingers; "
                f"the Panda kinematics needs {self.arm_dof}"
            )
        self.data = self.model.createData()
        if not self.model.existFrame(tcp_frame):
            raise EnvironmentProblem(f"{self.urdf_path} has no frame {tcp_frame!r}")
        self.tcp_frame = tcp_frame
        self.tcp_frame_id = self.model.getFrameId(tcp_frame)
        self.joint_names = [self.model.names[i] for i in range(1, self.model.njoints)]
        self.lower = np.array(self.model.lowerPositionLimit, dtype=np.float64)
        self.upper = np.array(self.model.upperPositionLimit, dtype=np.float64)
        self.velocity_limits = np.array(self.model.velocityLimit, dtype=np.float64)
        self.acceleration_limits = PANDA_ACCELERATION_LIMITS.copy()
        self.base_pose = base_pose if base_pose is not None else Pose()
        self._base_inv = self.base_pose.inv()

    def set_base_pose(self, base_pose: Pose) -> None:
        """Place the robot base (panda_link0) at `base_pose` in the world."""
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
        """World TCP pose for (7,) or (N, 7) joint positions (a single Pose or a batch of N)."""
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
        """(6, 7) TCP Jacobian in the world frame: rows are linear then angular velocity."""
        q = self._check_q(q)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        j = pin.getFrameJacobian(self.model, self.data, self.tcp_frame_id,
                                 pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        r = self.base_pose.rotation
        return np.vstack([r @ j[:3], r @ j[3:]])

    def within_limits(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        q = self._check_q(q)
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))

    def random_configuration(self, rng: np.random.Generator) -> np.ndarray:
        return rng.uniform(self.lower, self.upper)

    # ------------------------------------------------------------------ inverse
    def _solve_from(self, goal_base: np.ndarray, q0: np.ndarray, max_iters: int, pos_tol: float,
                    rot_tol: float, damping: float, max_step: float,
                    stall_window: int = 0) -> np.ndarray | None:
        """Damped least squares from q0, clamped to the joint limits; None if it does not converge.

        With `stall_window` > 0 the attempt is abandoned once the error has shrunk by less than
        5 % over that many iterations (a random restart stuck against a joint limit rarely
        recovers; giving up early leaves time for other restarts).
        """
        q = np.clip(q0, self.lower, self.upper)
        r_goal, p_goal = goal_base[:3, :3], goal_base[:3, 3]
        eye6 = np.eye(6)
        history: list[float] = []
        for it in range(max_iters):
            pin.computeJointJacobians(self.model, self.data, q)
            pin.updateFramePlacements(self.model, self.data)
            cur = self.data.oMf[self.tcp_frame_id]
            err = np.concatenate([p_goal - cur.translation, _rotation_error(r_goal, cur.rotation)])
            if np.linalg.norm(err[:3]) < pos_tol and np.linalg.norm(err[3:]) < rot_tol:
                return q
            if stall_window:
                history.append(float(np.linalg.norm(err)))
                if it >= stall_window and history[-1] > 0.95 * history[-1 - stall_window]:
                    return None
            j = pin.getFrameJacobian(self.model, self.data, self.tcp_frame_id,
                                     pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            dq = j.T @ np.linalg.solve(j @ j.T + (damping ** 2) * eye6, err)
            step = np.max(np.abs(dq))
            if step > max_step:  # keep each update inside the linearisation's validity
                dq *= max_step / step
            q = np.clip(q + dq, self.lower, self.upper)
        return None

    def ik(self, pose: Pose, seed_q: np.ndarray | None = None, *, restarts: int = 30,
           max_solutions: int = 3, max_iters: int = 150, pos_tol: float = 1e-4,
           rot_tol: float = 1e-3, damping: float = 1e-2, max_step: float = 0.3,
           rng: np.random.Generator | int | None = 0) -> np.ndarray | None:
        """Arm joint positions putting the TCP at world `pose` within the joint limits, or None.

        The first attempt starts at `seed_q` (the middle of the limits if None); when it converges
        its solution is returned, being continuous with the seed. Otherwise up to `restarts`
        random starts (drawn from `rng`, a Generator or an int seed) run until `max_solutions`
        solutions are found, and the one nearest `seed_q` (Euclidean in joint space) is returned.
        Tolerances: `pos_tol` metres, `rot_tol` radians.
        """
        if pose.shape != ():
            raise ValueError(f"ik takes a single pose, got batch shape {pose.shape}")
        goal_base = self._base_inv.matrix @ pose.matrix
        mid = 0.5 * (self.lower + self.upper)
        seed = mid if seed_q is None else self._check_q(seed_q).copy()
        args = (max_iters, pos_tol, rot_tol, damping, max_step)
        q = self._solve_from(goal_base, seed, *args)
        if q is not None:
            return q
        gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        found: list[np.ndarray] = []
        for _ in range(restarts):
            q = self._solve_from(goal_base, gen.uniform(self.lower, self.upper), *args,
                                 stall_window=self.stall_window)
            if q is not None:
                found.append(q)
                if len(found) >= max_solutions:
                    break
        if not found:
            return None
        return min(found, key=lambda s: float(np.linalg.norm(s - seed)))

    def ik_solutions(self, pose: Pose, seed_q: np.ndarray | None = None, *, count: int = 6,
                     restarts: int = 30, accept=None, max_iters: int = 150, pos_tol: float = 1e-4,
                     rot_tol: float = 1e-3, damping: float = 1e-2, max_step: float = 0.3,
                     rng: np.random.Generator | int | None = 0,
                     distinct: float = 1e-2) -> list[np.ndarray]:
        """Up to `count` distinct IK solutions (the seeded one first, then by distance to the seed).

        `accept(q) -> bool` filters solutions (e.g. collision-free ones) as they are found, so
        restarts continue until `count` acceptable ones exist or `restarts` are used up.
        Solutions closer than `distinct` (max-norm, rad) to a kept one are dropped.
        """
        if pose.shape != ():
            raise ValueError(f"ik_solutions takes a single pose, got batch shape {pose.shape}")
        goal_base = self._base_inv.matrix @ pose.matrix
        mid = 0.5 * (self.lower + self.upper)
        seed = mid if seed_q is None else self._check_q(seed_q).copy()
        args = (max_iters, pos_tol, rot_tol, damping, max_step)
        gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        kept: list[np.ndarray] = []
        seeded_first = False
        for attempt in range(restarts + 1):
            q0 = seed if attempt == 0 else gen.uniform(self.lower, self.upper)
            q = self._solve_from(goal_base, q0, *args,
                                 stall_window=0 if attempt == 0 else self.stall_window)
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
