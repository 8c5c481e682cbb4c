"""An independent collision check of finished joint paths, for tests and the benchmark.

It shares no collision code with the planner: Pinocchio reads the URDF's own (non-convex)
collision meshes into a `pinocchio.GeometryModel`, obstacles become coal (hpp-fcl) shapes, the
SRDF's disabled pairs are removed by Pinocchio's own SRDF reader (and the pairs whose joint joins
them, read from Pinocchio's model), and `pinocchio.computeCollisions` tests every remaining pair.
The planner uses convex hulls, which contain these meshes, so a path the planner accepts must
pass here.
"""

from __future__ import annotations

from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from foci_core.geometry.se3 import Pose
from foci_core.robot.kinematics import RobotKinematics, urdf_xml
from foci_core.types import CollisionObject, PlanningScene


def _coal_geometry(obj: CollisionObject):
    if obj.box_half_extents is not None:
        return coal.Box(*(2.0 * np.asarray(obj.box_half_extents, dtype=np.float64)))
    bvh = coal.BVHModelOBBRSS()
    v = np.asarray(obj.mesh.vertices, dtype=np.float64)
    f = np.asarray(obj.mesh.faces, dtype=np.int64)
    bvh.beginModel(len(f), len(v))
    bvh.addVertices(v)
    bvh.addTriangles(f)
    bvh.endModel()
    return bvh


class IndependentChecker:
    """Dense collision check of joint paths in a scene, with Pinocchio + coal."""

    def __init__(
        self,
        kin: RobotKinematics,
        srdf_path: str | Path | None,
        scene: PlanningScene,
        finger_opening: float | None = None,
    ):
        """`kin`'s robot (its description names the arm, the held joints and the gripper) in
        `scene`; fingers at `finger_opening` (None: as the description holds them)."""
        self.kin = kin
        description = kin.description
        urdf = str(kin.urdf_path)
        xml = urdf_xml(kin.urdf_path)  # continuous joints as revolute: one angle each
        self.model = pin.buildModelFromXML(xml)
        self.geom = pin.buildGeomFromUrdfString(
            self.model, xml, pin.GeometryType.COLLISION, package_dirs=[str(Path(urdf).parent)]
        )
        self.base = kin.base_pose.matrix
        base_inv = np.linalg.inv(self.base)
        self._arm_idx = [self.model.joints[self.model.getJointId(n)].idx_q for n in description.arm_joints]
        self._q = pin.neutral(self.model)
        held = description.held()
        if finger_opening is not None:
            held.update({j: finger_opening for j in description.finger_joints})
        for name, value in held.items():
            if self.model.existJointName(name):
                self._q[self.model.joints[self.model.getJointId(name)].idx_q] = value
        gripper = set(description.gripper_links)
        static = self._static_links()
        n_robot = len(self.geom.geometryObjects)
        robot_names = [g.name for g in self.geom.geometryObjects]
        attached = scene.attached
        self._names: list[str] = [self._link_of(n) for n in robot_names]
        for obj in scene.obstacles:
            if attached is not None and obj.name == attached.name:
                continue
            m = base_inv @ obj.pose.matrix  # the model's world is the robot base frame
            go = pin.GeometryObject(f"obstacle:{obj.name}", 0, 0, pin.SE3(m[:3, :3], m[:3, 3]), _coal_geometry(obj))
            self.geom.addGeometryObject(go)
            self._names.append(obj.name)
        attached_id = None
        if attached is not None:
            hand_frame = self.model.frames[self.model.getFrameId(kin.tcp_frame)]
            joint = hand_frame.parentJoint
            # attached pose is relative to the TCP; Pinocchio wants it in the parent joint frame
            m = hand_frame.placement.homogeneous @ attached.pose.matrix
            go = pin.GeometryObject(
                f"attached:{attached.name}",
                joint,
                hand_frame.parentFrame,
                pin.SE3(m[:3, :3], m[:3, 3]),
                _coal_geometry(attached),
            )
            attached_id = self.geom.addGeometryObject(go)
            self._names.append(attached.name)
        self.geom.addAllCollisionPairs()
        if srdf_path is not None and Path(srdf_path).is_file():
            pin.removeCollisionPairs(self.model, self.geom, str(srdf_path))
        allowed = {frozenset(p) for p in scene.allowed_contacts}
        adjacent = self._adjacent_links()

        def labels(i: int) -> set[str]:
            name = self._names[i]
            out = {name}
            if i < n_robot:
                out.add("robot")
                if name in gripper:
                    out.add("gripper")
            return out

        keep = []
        for cp in self.geom.collisionPairs:
            a, b = cp.first, cp.second
            la, lb = labels(a), labels(b)
            if a >= n_robot and b >= n_robot and attached_id not in (a, b):
                continue  # two obstacles
            if attached_id in (a, b):
                other = b if a == attached_id else a
                if other < n_robot and self._names[other] in gripper:
                    continue
                if other >= n_robot and self._names[other] == attached.name:
                    continue
            if a < n_robot and b < n_robot and self._names[a] == self._names[b]:
                continue
            if a < n_robot and b < n_robot and frozenset((self._names[a], self._names[b])) in adjacent:
                continue  # joined by a joint
            if a < n_robot and b < n_robot and self._names[a] in static and self._names[b] in static:
                continue  # neither moves
            if (a < n_robot and self._names[a] in static and b >= n_robot) or (
                b < n_robot and self._names[b] in static and a >= n_robot
            ):
                continue  # a base on the table: no motion changes its contacts
            if any(frozenset((x, y)) in allowed for x in la for y in lb):
                continue
            keep.append(cp)
        self.geom.removeAllCollisionPairs()
        for cp in keep:
            self.geom.addCollisionPair(cp)
        self.data = self.model.createData()
        self.geom_data = pin.GeometryData(self.geom)

    def _static_links(self) -> set[str]:
        """Links whose pose no arm joint changes (they may still hang from locked joints)."""
        arm = {self.model.getJointId(n) for n in self.kin.description.arm_joints}
        moving = set()
        for jid in range(1, self.model.njoints):
            j, chain = jid, False
            while j > 0:
                if j in arm:
                    chain = True
                    break
                j = self.model.parents[j]
            if chain:
                moving.add(jid)
        return {g.name.rsplit("_", 1)[0] for g in self.geom.geometryObjects if g.parentJoint not in moving}

    def _adjacent_links(self) -> set[frozenset[str]]:
        """Pairs of links with geometry joined by one joint (or by joints of links without any)."""
        with_geometry: dict[int, str] = {}
        for g in self.geom.geometryObjects:
            with_geometry.setdefault(g.parentFrame, g.name.rsplit("_", 1)[0])
        pairs = set()
        for frame_id, link in with_geometry.items():
            f = self.model.frames[frame_id].parentFrame
            while f > 0 and f not in with_geometry:
                f = self.model.frames[f].parentFrame
            if f in with_geometry:
                pairs.add(frozenset((link, with_geometry[f])))
        return pairs

    @staticmethod
    def _link_of(geometry_name: str) -> str:
        # Pinocchio names URDF collision geometries "<link>_<index>"
        return geometry_name.rsplit("_", 1)[0]

    def contacts(self, q: np.ndarray) -> list[tuple[str, str]]:
        full = self._q.copy()
        full[self._arm_idx] = q
        pin.computeCollisions(self.model, self.data, self.geom, self.geom_data, full, False)
        out = []
        for k, res in enumerate(self.geom_data.collisionResults):
            if res.isCollision():
                cp = self.geom.collisionPairs[k]
                out.append((self._names[cp.first], self._names[cp.second]))
        return out

    def path_contacts(self, path: np.ndarray, resolution: float = 0.005) -> list[tuple[int, list]]:
        """Every dense sample of the piecewise-linear joint path that collides: (segment, pairs)."""
        path = np.asarray(path, dtype=np.float64)
        hits = []
        c = self.contacts(path[0])
        if c:
            hits.append((0, c))
        for i, (a, b) in enumerate(zip(path[:-1], path[1:])):
            steps = max(1, int(np.ceil(np.max(np.abs(b - a)) / resolution)))
            for k in range(1, steps + 1):
                c = self.contacts(a + (b - a) * (k / steps))
                if c:
                    hits.append((i, c))
                    break
        return hits

    def tcp_pose(self, q: np.ndarray) -> Pose:
        return self.kin.fk(q)
