"""The robot's self-filter: its own link meshes, posed by forward kinematics at the measured joint
state, take the camera points that lie on them (as a real robot's URDF filter does).

The URDF is read once per robot (Pinocchio for the kinematics, trimesh for the visual meshes,
URDF boxes, cylinders and spheres as primitives); each link's surface is sampled densely in its
own frame and kept as a KD-tree, so that a picture costs one transform and one tree query per
link for the points inside its bounding sphere. The fingers are posed at the opening the gripper
measures (`RobotState.gripper_width`); where none is known, open it is the joints' upper limit
and closed (on an object or not) the opening, among a few, whose posed fingers explain the most
points near the hand.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from foci_core.errors import EnvironmentProblem
from foci_core.geometry.se3 import Pose

_CONTINUOUS_LIMIT = 2 * np.pi
FINGER_OPENINGS = 9  # openings tried when the gripper is closed
_MESH_SAMPLES: dict[tuple, np.ndarray | None] = {}  # (mesh file, scale, spacing) -> samples


@dataclass
class LinkSurface:
    """Surface samples of one link's visual geometry, in the link's frame."""

    link: str
    frame_id: int  # Pinocchio frame of the link
    tree: cKDTree
    centre: np.ndarray
    radius: float
    finger: bool  # moved by a finger joint


def _origin(element) -> np.ndarray:
    """4x4 transform of a URDF <origin> (identity when absent)."""
    from scipy.spatial.transform import Rotation

    m = np.eye(4)
    origin = element.find("origin") if element is not None else None
    if origin is None:
        return m
    m[:3, :3] = Rotation.from_euler("xyz", [float(v) for v in origin.get("rpy", "0 0 0").split()]).as_matrix()
    m[:3, 3] = [float(v) for v in origin.get("xyz", "0 0 0").split()]
    return m


def _geometry_samples(geometry, base: Path, spacing: float, rng: np.random.Generator) -> np.ndarray | None:
    """Surface points of one URDF <geometry> in its own frame, about `spacing` apart."""
    import trimesh

    mesh = None
    if (node := geometry.find("mesh")) is not None:
        path = base / node.get("filename").replace("package://", "")
        if not path.is_file():
            raise EnvironmentProblem(f"robot model: mesh file {path} (from its URDF) does not exist")
        scale = tuple(float(v) for v in node.get("scale", "1 1 1").split())
        key = (str(path.resolve()), scale, spacing)
        if key not in _MESH_SAMPLES:  # robots of one family share their mesh files
            mesh = trimesh.load(path, force="mesh", process=False)
            mesh.apply_scale(scale)
            _MESH_SAMPLES[key] = _surface_samples(mesh, spacing, rng)
        return _MESH_SAMPLES[key]
    elif (node := geometry.find("box")) is not None:
        mesh = trimesh.creation.box([float(v) for v in node.get("size").split()])
    elif (node := geometry.find("cylinder")) is not None:
        mesh = trimesh.creation.cylinder(float(node.get("radius")), float(node.get("length")))
    elif (node := geometry.find("sphere")) is not None:
        mesh = trimesh.creation.icosphere(3, float(node.get("radius")))
    return _surface_samples(mesh, spacing, rng)


def _surface_samples(mesh, spacing: float, rng: np.random.Generator) -> np.ndarray | None:
    import trimesh

    if mesh is None or mesh.area <= 0:
        return None
    count = int(np.clip(mesh.area / spacing**2, 200, 200_000))
    points, _ = trimesh.sample.sample_surface(mesh, count, seed=rng)
    return np.vstack([np.asarray(points, float), np.asarray(mesh.vertices, float)])


class RobotSurface:
    """A robot's visual surface, posed at a joint state; `distance` of world points to it."""

    def __init__(self, urdf: Path, spacing: float = 0.003):
        import pinocchio as pin

        urdf = Path(urdf)
        if not urdf.is_file():
            raise EnvironmentProblem(f"robot model: URDF {urdf} does not exist")
        root = ET.parse(urdf).getroot()
        for joint in root.iter("joint"):  # one angle per joint: continuous as revolute
            if joint.get("type") == "continuous":
                joint.set("type", "revolute")
                limit = joint.find("limit")
                if limit is None:
                    limit = ET.SubElement(joint, "limit", effort="0", velocity="1")
                limit.set("lower", repr(-_CONTINUOUS_LIMIT))
                limit.set("upper", repr(_CONTINUOUS_LIMIT))
        self.model = pin.buildModelFromXML(ET.tostring(root, encoding="unicode"))
        self.data = self.model.createData()
        self._pin = pin
        finger_joints = {j.get("name") for j in root.iter("joint") if j.get("type") == "prismatic"}
        finger_links = {j.find("child").get("link") for j in root.iter("joint") if j.get("name") in finger_joints}
        self.finger_joints = sorted(finger_joints)
        self.links: list[LinkSurface] = []
        for link in root.iter("link"):
            parts = []
            elements = link.findall("visual") or link.findall("collision")
            for element in elements:
                geometry = element.find("geometry")
                # a generator of its own per shape: its samples do not depend on what was loaded before
                samples = (
                    None
                    if geometry is None
                    else _geometry_samples(geometry, urdf.parent, spacing, np.random.default_rng(0))
                )
                if samples is not None:
                    m = _origin(element)
                    parts.append(samples @ m[:3, :3].T + m[:3, 3])
            if not parts:
                continue
            points = np.vstack(parts)
            name = link.get("name")
            if not self.model.existFrame(name):
                continue
            centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
            self.links.append(
                LinkSurface(
                    name,
                    self.model.getFrameId(name),
                    cKDTree(points),
                    centre,
                    float(np.max(np.linalg.norm(points - centre, axis=1))),
                    name in finger_links,
                )
            )
        self.arm_joints = [
            self.model.names[j] for j in range(1, self.model.njoints) if self.model.names[j] not in finger_joints
        ]

    # ------------------------------------------------------------------ kinematics
    def configuration(
        self, qpos: np.ndarray, held: dict[str, float], arm_joints: tuple[str, ...] | None, opening: float | None
    ) -> np.ndarray:
        """Pinocchio q: the arm joints from `qpos`, the fingers at `opening` (None: their upper
        limit), every other joint at its `held` value (else 0)."""
        pin = self._pin
        q = pin.neutral(self.model)
        qpos = np.asarray(qpos, float).ravel()
        arm = (
            list(arm_joints)
            if arm_joints
            else self.arm_joints[-len(qpos) :]
            if len(qpos) <= len(self.arm_joints)
            else self.arm_joints
        )
        values = {**held, **dict(zip(arm, qpos))}
        for jid in range(1, self.model.njoints):
            name = self.model.names[jid]
            idx = self.model.joints[jid].idx_q
            if self.model.joints[jid].nq != 1:
                continue
            if name in self.finger_joints:
                q[idx] = self.model.upperPositionLimit[idx] if opening is None else opening
            elif name in values:
                q[idx] = values[name]
        return q

    def link_poses(self, q: np.ndarray, base: Pose) -> list[np.ndarray]:
        pin = self._pin
        pin.framesForwardKinematics(self.model, self.data, q)
        b = base.matrix
        return [b @ self.data.oMf[link.frame_id].homogeneous for link in self.links]

    def frame_pose(self, name: str, q: np.ndarray, base: Pose) -> np.ndarray | None:
        if not self.model.existFrame(name):
            return None
        self._pin.framesForwardKinematics(self.model, self.data, q)
        return base.matrix @ self.data.oMf[self.model.getFrameId(name)].homogeneous

    def finger_upper(self) -> float:
        ids = [self.model.getJointId(n) for n in self.finger_joints]
        return float(min(self.model.upperPositionLimit[self.model.joints[j].idx_q] for j in ids)) if ids else 0.0

    # ------------------------------------------------------------------ distances
    def near(
        self,
        points: np.ndarray,
        poses: list[np.ndarray],
        margin: float,
        finger_margin: float,
        fingers_only: bool = False,
    ) -> np.ndarray:
        """(N,) bool: points within `margin` of a link (`finger_margin` of a finger link)."""
        hit = np.zeros(len(points), dtype=bool)
        chosen = [(link, pose) for link, pose in zip(self.links, poses) if link.finger or not fingers_only]
        if not chosen or not len(points):
            return hit
        centres = np.array([pose[:3, :3] @ link.centre + pose[:3, 3] for link, pose in chosen])
        reach = np.array([link.radius for link, _ in chosen])[:, None] + max(margin, finger_margin)
        lo, hi = np.min(centres - reach, axis=0), np.max(centres + reach, axis=0)
        # one cheap box test first: most of a picture is table and background, far from the arm
        inside = np.nonzero(np.all((points >= lo) & (points <= hi), axis=1))[0]
        subset = points[inside]
        for (link, pose), centre in zip(chosen, centres):
            m = finger_margin if link.finger else margin
            offset = subset - centre
            candidates = np.nonzero(np.einsum("ij,ij->i", offset, offset) < (link.radius + m) ** 2)[0]
            if not len(candidates):
                continue
            local = (subset[candidates] - pose[:3, 3]) @ pose[:3, :3]
            d, _ = link.tree.query(local, k=1, distance_upper_bound=m)
            hit[inside[candidates[np.isfinite(d)]]] = True
        return hit


def robot_mask(
    surface: RobotSurface,
    points: np.ndarray,
    qpos: np.ndarray,
    base: Pose,
    closed: bool,
    held: dict[str, float],
    arm_joints: tuple[str, ...] | None,
    margin: float,
    finger_margin: float,
    width: float | None = None,
) -> np.ndarray:
    """(N,) bool: the points on the robot at this joint state. The fingers are posed at the
    measured opening `width` (m, both fingers together) where the gripper gives one; else closed
    fingers at the opening that explains the most points, open ones at their limit."""
    opening = None
    if width is not None and surface.finger_joints:
        opening = float(np.clip(width / len(surface.finger_joints), 0.0, surface.finger_upper()))
    elif closed and surface.finger_joints:
        best = -1
        hand_free = surface.configuration(qpos, held, arm_joints, None)
        poses = surface.link_poses(hand_free, base)
        # only the points around the hand decide the fingers' opening
        fingers = [p for link, p in zip(surface.links, poses) if link.finger]
        centre = np.mean([p[:3, 3] for p in fingers], axis=0)
        local = points[np.sum((points - centre) ** 2, axis=1) < 0.12**2]
        upper = surface.finger_upper()
        step = upper / (FINGER_OPENINGS - 1)
        # coarse, then fine around the best: a few tenths of a millimetre decide a finger's edge
        for values in (np.linspace(0.0, upper, FINGER_OPENINGS), None):
            if values is None:
                values = np.clip(np.linspace(opening - step, opening + step, FINGER_OPENINGS), 0.0, upper)
            for value in values:
                q = surface.configuration(qpos, held, arm_joints, float(value))
                count = int(
                    np.count_nonzero(
                        surface.near(local, surface.link_poses(q, base), margin, finger_margin, fingers_only=True)
                    )
                )
                if count > best:
                    best, opening = count, float(value)
    q = surface.configuration(qpos, held, arm_joints, opening)
    return surface.near(points, surface.link_poses(q, base), margin, finger_margin)
