"""Collision checking of a robot against a planning scene with python-fcl.

`RobotCollisionModel` holds the robot's link shapes (URDF collision meshes as convex hulls), the
self-collision pairs left after the SRDF's disabled pairs and the pairs joined by a joint, and
optionally another gripper's geometry in place of the robot's own hand. `CollisionChecker` binds it to one
`PlanningScene`: the static
obstacles, the object held in the hand (attached to the TCP) and the pairs allowed to touch.

Names in `PlanningScene.allowed_contacts` are obstacle names, the attached object's name, robot
link names, or the groups "gripper" (hand and fingers) and "robot" (every link).
"""

from __future__ import annotations

import functools
import hashlib
from collections import deque
from collections.abc import Callable
from pathlib import Path

import fcl
import numpy as np

from foci_core.geometry.se3 import Pose
from foci_core.robot.kinematics import RobotKinematics
from foci_core.types import CollisionObject, PlanningScene

from .geometry import Shape, obstacle_shape, padded_shape, srdf_disabled_pairs, urdf_adjacent_pairs, urdf_link_shapes

GRIPPER_GROUP = "gripper"


@functools.lru_cache(maxsize=8)
def _robot_shapes(urdf_path: Path, padding: float) -> tuple[dict[str, list[Shape]], dict[int, Shape]]:
    """A URDF's link hulls and each one padded (by the hull's id), made once per process: the
    hulls are most of a planner's set-up, which a policy runs at every episode. The shapes are
    never changed after they are made, so the models built from them share them."""
    shapes = urdf_link_shapes(urdf_path)
    padded = {id(s): padded_shape(s, padding) for link_shapes in shapes.values() for s in link_shapes}
    return shapes, padded


ROBOT_GROUP = "robot"
PANDA_GRIPPER_LINKS = ("panda_hand", "panda_leftfinger", "panda_rightfinger")
TCP_PARENT = "__tcp__"


def _normalise_pairs(pairs) -> set[frozenset[str]]:
    return {frozenset(p) for p in pairs}


class RobotCollisionModel:
    """The robot's collision shapes on the kinematic model `kin`.

    Links no arm joint moves (`static_links`: a Panda's base, a Fetch's base, torso and head) are
    not checked against the scene, where no motion can change their contacts, nor against each
    other; they are checked against the links that move.
    """

    def __init__(self, kin: RobotKinematics, srdf_path: str | Path | None = None, padding: float = 0.0):
        """`padding` (m) grows the shapes checked against obstacles (self-collision uses the
        exact hulls): it covers what a sampled edge check can miss between its samples.
        `srdf_path` None: the robot description's SRDF."""
        self.kin = kin
        self.padding = float(padding)
        srdf = srdf_path if srdf_path is not None else kin.description.srdf
        self._urdf_shapes, self._padded = _robot_shapes(Path(kin.urdf_path), self.padding)
        self.disabled = srdf_disabled_pairs(Path(srdf) if srdf else None) | urdf_adjacent_pairs(
            kin.urdf_path, set(self._urdf_shapes)
        )
        self.static_links = frozenset(kin.static_frames())
        self.robot_gripper_links: tuple[str, ...] = tuple(kin.description.gripper_links)
        self.gripper_links: tuple[str, ...] = self.robot_gripper_links
        self.set_gripper_geometry(None)

    def set_gripper_geometry(self, shapes: list[CollisionObject] | None, tcp_offset: Pose | None = None) -> None:
        """Mount another gripper: drop the robot's hand and fingers, add `shapes` fixed to the TCP.

        `shapes` are given in the gripper's TCP frame; `tcp_offset` is that frame in the arm's
        TCP frame. They inherit the hand's SRDF exemptions. None restores the robot's own hand.
        """
        hand = self.robot_gripper_links[0]
        shapes_out: list[tuple[str, Shape]] = []  # (parent frame, shape)
        for link, link_shapes in self._urdf_shapes.items():
            if shapes is not None and link in self.robot_gripper_links:
                continue
            shapes_out.extend((link, s) for s in link_shapes)
        if shapes is not None:
            offset = np.eye(4) if tcp_offset is None else tcp_offset.matrix
            for obj in shapes:
                s = obstacle_shape(obj, "convex")
                s.local = offset @ s.local
                s.name = hand  # same self-collision rules as the hand it replaces
                shapes_out.append((TCP_PARENT, s))
        self.parents = [p for p, _ in shapes_out]
        self.shapes = [s for _, s in shapes_out]
        self.objects = [s.make_object() for s in self.shapes]
        self.padded_shapes = [self._padded.get(id(s)) or padded_shape(s, self.padding) for s in self.shapes]
        self.padded_objects = [s.make_object() for s in self.padded_shapes]
        frames = sorted({p for p in self.parents if p != TCP_PARENT})
        self.frame_names = frames + [TCP_PARENT]
        self._frame_ids = [self.kin.model.getFrameId(f) for f in frames] + [self.kin.tcp_frame_id]
        self._shape_frame = np.array([self.frame_names.index(p) for p in self.parents])
        self._local = np.stack([s.local for s in self.shapes])

    def labels(self, index: int) -> set[str]:
        link = self.shapes[index].name
        out = {link, ROBOT_GROUP}
        if link in self.gripper_links:
            out.add(GRIPPER_GROUP)
        return out

    def frame_poses(self, q: np.ndarray) -> np.ndarray:
        """(F, 4, 4) world poses of the frames shapes hang from; the TCP frame last."""
        import pinocchio as pin

        pin.framesForwardKinematics(self.kin.model, self.kin.data, np.asarray(q, dtype=np.float64))
        mats = np.stack([self.kin.data.oMf[i].homogeneous for i in self._frame_ids])
        return self.kin.base_pose.matrix @ mats

    def shape_poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(S, 4, 4) world poses of the robot shapes, and the TCP's world pose."""
        frames = self.frame_poses(q)
        return frames[self._shape_frame] @ self._local, frames[-1]


class CollisionChecker:
    """Is a configuration (or a straight joint-space edge) free in one planning scene?"""

    def __init__(
        self,
        robot: RobotCollisionModel,
        scene: PlanningScene,
        mesh_mode: str = "mesh",
        extra_allowed=(),
        check_self: bool = True,
        padded: bool = True,
    ):
        """`padded`: check the robot's grown shapes (`RobotCollisionModel.padding`) against the
        obstacles; False uses the exact hulls (for dense Cartesian tracking near contact)."""
        self.robot = robot
        self.scene = scene
        allowed = _normalise_pairs(scene.allowed_contacts) | _normalise_pairs(extra_allowed)
        attached = scene.attached
        named = {n for pair in allowed for n in pair} | ({attached.name} if attached else set())
        obstacles = _drop_duplicates(scene.obstacles, named)
        # The held object also appears among the simulator's obstacles: it moves with the hand.
        self.obstacles = [o for o in obstacles if attached is None or o.name != attached.name]
        self.static = [obstacle_shape(o, mesh_mode) for o in self.obstacles]
        self.static_objects = []
        lo, hi = [], []
        for s in self.static:
            obj = s.make_object()
            obj.setTransform(fcl.Transform(s.local[:3, :3], s.local[:3, 3]))
            self.static_objects.append(obj)
            w = s.vertices @ s.local[:3, :3].T + s.local[:3, 3]
            lo.append(w.min(axis=0))
            hi.append(w.max(axis=0))
        self.static_lo = np.array(lo).reshape(-1, 3)
        self.static_hi = np.array(hi).reshape(-1, 3)

        n_robot = len(robot.shapes)
        self.attached_shape = obstacle_shape(attached, mesh_mode) if attached is not None else None
        self.moving_objects = list(robot.objects)
        self.env_objects = list(robot.padded_objects if padded else robot.objects)
        moving_labels = [robot.labels(i) for i in range(n_robot)]
        centers = [s.center for s in robot.shapes]
        grow = robot.padding if padded else 0.0
        radii = [s.radius + grow for s in robot.shapes]
        if self.attached_shape is not None:
            self.moving_objects.append(self.attached_shape.make_object())
            self.env_objects.append(self.moving_objects[-1])
            moving_labels.append({attached.name})
            centers.append(self.attached_shape.center)
            radii.append(self.attached_shape.radius)
        self.moving_labels = moving_labels
        self._centers = np.array(centers)
        self._radii = np.array(radii)

        def allowed_pair(a: set[str], b: set[str]) -> bool:
            return any(frozenset((x, y)) in allowed for x in a for y in b)

        env_pairs = []
        for i, labels in enumerate(moving_labels):
            if i < n_robot and robot.shapes[i].name in robot.static_links:
                continue  # a base on the table, a torso: no motion can change their contacts
            for j, o in enumerate(self.obstacles):
                if not allowed_pair(labels, {o.name}):
                    env_pairs.append((i, j))
        self_pairs = []
        if check_self:
            for i in range(len(moving_labels)):
                for k in range(i + 1, len(moving_labels)):
                    a, b = moving_labels[i], moving_labels[k]
                    if i < n_robot and k < n_robot:
                        la, lb = robot.shapes[i].name, robot.shapes[k].name
                        if la == lb or frozenset((la, lb)) in robot.disabled:
                            continue
                        if la in robot.static_links and lb in robot.static_links:
                            continue  # neither moves
                    elif k >= n_robot:  # the held object against a robot shape
                        if robot.shapes[i].name in robot.gripper_links:
                            continue  # it is held by the gripper: contact is the point
                    if allowed_pair(a, b):
                        continue
                    self_pairs.append((i, k))
        self.env_pairs = np.array(env_pairs, dtype=np.int64).reshape(-1, 2)
        self.self_pairs = np.array(self_pairs, dtype=np.int64).reshape(-1, 2)
        self._request = fcl.CollisionRequest()
        self.checks = 0  # configurations checked, for statistics
        # near a start or goal: pairs skipped, and pairs checked with the exact hulls
        self._relaxations: list[tuple[np.ndarray, float, set, set]] = []

    # ----------------------------------------------------------------- one configuration
    def _moving_poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        poses, tcp = self.robot.shape_poses(q)
        if self.attached_shape is not None:
            poses = np.concatenate([poses, (tcp @ self.attached_shape.local)[None]], axis=0)
        return poses, tcp

    def _candidates(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pairs whose bounding volumes overlap (sphere vs AABB, sphere vs sphere)."""
        c = np.einsum("sij,sj->si", poses[:, :3, :3], self._centers) + poses[:, :3, 3]
        env = self.env_pairs
        if len(env):
            ci, j = c[env[:, 0]], env[:, 1]
            nearest = np.clip(ci, self.static_lo[j], self.static_hi[j])
            env = env[np.linalg.norm(ci - nearest, axis=1) <= self._radii[env[:, 0]]]
        sp = self.self_pairs
        if len(sp):
            d = np.linalg.norm(c[sp[:, 0]] - c[sp[:, 1]], axis=1)
            sp = sp[d <= self._radii[sp[:, 0]] + self._radii[sp[:, 1]]]
        return env, sp

    def _hit(self, a: fcl.CollisionObject, b: fcl.CollisionObject) -> bool:
        result = fcl.CollisionResult()
        return fcl.collide(a, b, self._request, result) > 0

    def _in_hand(self, i: int) -> bool:
        """A shape of the gripper or the held object (not of the arm)."""
        return i >= len(self.robot.shapes) or self.robot.shapes[i].name in self.robot.gripper_links

    def relax_endpoint(self, q: np.ndarray, radius: float, leave_contacts: bool) -> list[tuple[str, str]]:
        """Relax the check near an endpoint (start or goal) of a motion; return what still collides.

        The padding can overlap an obstacle that the exact hulls clear (a goal 3 mm above the
        table): such pairs are checked with the exact hulls while the TCP is within `radius` m
        of its pose at `q`. With `leave_contacts` (a start), real contacts of the gripper or the
        held object are ignored there too, so that a grasped object resting on the table, or
        fingers that just let go, can move away. The returned contacts make `q` unusable.
        """
        padded = self._colliding(q, first_only=False)
        exact = set(self._colliding(q, first_only=False, exact=True))
        skip = {
            h for h in exact if leave_contacts and (self._in_hand(h[1]) or (h[0] == "self" and self._in_hand(h[2])))
        }
        exact_only = {h for h in padded if h not in exact}
        if (skip or exact_only) and radius > 0:
            centre = self.robot.shape_poses(q)[1][:3, 3].copy()
            self._relaxations.append((centre, float(radius), skip, exact_only))
        elif radius <= 0:
            return [self._pair_names(h) for h in padded]
        return [self._pair_names(h) for h in exact if h not in skip]

    def _pair_names(self, hit: tuple[str, int, int]) -> tuple[str, str]:
        kind, i, j = hit
        return self._name(i), (self.obstacles[j].name if kind == "env" else self._name(j))

    def contacts(self, q: np.ndarray, first_only: bool = False, exact: bool = False) -> list[tuple[str, str]]:
        """The colliding (moving, other) name pairs at `q` (`exact`: without the padding)."""
        return [self._pair_names(h) for h in self._colliding(q, first_only, exact)]

    def _colliding(self, q: np.ndarray, first_only: bool, exact: bool = False) -> list[tuple[str, int, int]]:
        self.checks += 1
        poses, tcp = self._moving_poses(q)
        env, sp = self._candidates(poses)
        skip: set = set()
        use_exact: set = set()
        for centre, radius, skipped, exact_pairs in self._relaxations:
            if float(np.linalg.norm(tcp[:3, 3] - centre)) < radius:
                skip |= skipped
                use_exact |= exact_pairs

        def placer(objects: list) -> Callable[[int], fcl.CollisionObject]:
            """Object `i` of `objects` at pose `i`, placed once, on first use."""
            placed: set[int] = set()

            def place(i: int) -> fcl.CollisionObject:
                obj = objects[i]
                if i not in placed:
                    obj.setTransform(fcl.Transform(poses[i, :3, :3], poses[i, :3, 3]))
                    placed.add(i)
                return obj

            return place

        place, place_env = placer(self.moving_objects), placer(self.env_objects)

        found: list[tuple[str, int, int]] = []
        for i, j in env:
            key = ("env", i, j)
            if key in skip:
                continue
            robot_obj = place(i) if exact or key in use_exact else place_env(i)
            if self._hit(robot_obj, self.static_objects[j]):
                found.append(("env", int(i), int(j)))
                if first_only:
                    return found
        for i, k in sp:
            if ("self", i, k) in skip:
                continue
            if self._hit(place(i), place(k)):
                found.append(("self", int(i), int(k)))
                if first_only:
                    return found
        return found

    def _name(self, i: int) -> str:
        if i < len(self.robot.shapes):
            return self.robot.shapes[i].name
        return self.scene.attached.name

    def in_collision(self, q: np.ndarray) -> bool:
        return bool(self.contacts(q, first_only=True))

    # ----------------------------------------------------------------- motions
    def edge_free(self, q0: np.ndarray, q1: np.ndarray, resolution: float, check_ends: bool = False) -> bool:
        """Straight joint-space motion q0 -> q1 sampled every `resolution` rad (max-norm).

        Samples are visited in bisection order so that a collision in the middle is found early.
        """
        steps = int(np.ceil(np.max(np.abs(q1 - q0)) / resolution))
        if check_ends and (self.in_collision(q0) or self.in_collision(q1)):
            return False
        if steps <= 1:
            return True
        for k in _bisection_order(steps):
            if self.in_collision(q0 + (q1 - q0) * (k / steps)):
                return False
        return True

    def path_free(self, path: np.ndarray, resolution: float) -> bool:
        if self.in_collision(path[0]):
            return False
        for a, b in zip(path[:-1], path[1:]):
            if self.in_collision(b) or not self.edge_free(a, b, resolution):
                return False
        return True

    def first_collision(self, path: np.ndarray, resolution: float) -> tuple[int, list[tuple[str, str]]] | None:
        """(segment index, contacts) of the first collision along a path, or None if it is free."""
        for idx, (a, b) in enumerate(zip(path[:-1], path[1:])):
            steps = max(1, int(np.ceil(np.max(np.abs(b - a)) / resolution)))
            for k in range(0 if idx == 0 else 1, steps + 1):
                hits = self.contacts(a + (b - a) * (k / steps), first_only=True)
                if hits:
                    return idx, hits
        return None


def _geometry_key(obj: CollisionObject) -> tuple:
    if obj.box_half_extents is not None:
        shape = ("box", np.round(np.asarray(obj.box_half_extents, float), 6).tobytes())
    elif obj.mesh is not None:
        v = np.round(np.asarray(obj.mesh.vertices, float), 6)
        shape = ("mesh", hashlib.sha1(v.tobytes() + np.asarray(obj.mesh.faces, np.int64).tobytes()).hexdigest())
    else:
        shape = ("none", obj.name)
    return shape, np.round(obj.pose.matrix, 5).tobytes()


def _drop_duplicates(obstacles: list[CollisionObject], named: set[str]) -> list[CollisionObject]:
    """One object per (geometry, pose): a simulator may list an object under two names (its
    actor's and the task's); the copy named in allowed contacts or held in the hand is kept."""
    groups: dict[tuple, list[CollisionObject]] = {}
    for obj in obstacles:
        groups.setdefault(_geometry_key(obj), []).append(obj)
    out = []
    for group in groups.values():
        preferred = [o for o in group if o.name in named]
        out.append(preferred[0] if preferred else group[0])
    return out


def _bisection_order(steps: int) -> list[int]:
    """Interior sample indices 1..steps-1, coarse to fine (midpoint first), each once."""
    order, queue = [], deque([(0, steps)])
    while queue:
        lo, hi = queue.popleft()
        if hi - lo < 2:
            continue
        mid = (lo + hi) // 2
        order.append(mid)
        queue.append((lo, mid))
        queue.append((mid, hi))
    return order
