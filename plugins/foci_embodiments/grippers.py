"""Gripper adapters: where each gripper's TCP sits relative to the robot's TCP frame, and its shape.

A skill is learned for the canonical TCP (the Panda hand's grasp point `panda_hand_tcp`, 0.1034 m
past the flange; y = closing direction, z = approach). A gripper's own grasp point
X = `tcp_offset` (in the robot's TCP frame) must reach a canonical goal T, so the robot's TCP goes
to T @ X^-1 (`to_robot`). The Robotiq adapter sits on the Panda's flange (the robot's TCP frame
is `panda_hand_tcp`); the Fetch adapter is Fetch's own gripper, TCP frame `gripper_link`.
"""

from __future__ import annotations

import numpy as np

from foci_core.geometry.se3 import Pose
from foci_core.parts.interfaces import Embodiment
from foci_core.types import CollisionObject

from .config import FetchGripperConfig, PandaGripperConfig, RobotiqGripperConfig

PANDA_HAND_TCP_LENGTH = 0.1034  # panda_hand -> panda_hand_tcp in panda_v2.urdf
PANDA_FINGERTIP_PAST_TCP = 0.0095  # the Panda's finger hulls end this far past its TCP along z
# Fetch's finger links reach 3.1 cm past the origin of `gripper_link` along its x axis (fetch.urdf)
FETCH_FINGERTIP_PAST_GRIPPER_LINK = 0.031


class PandaGripper(Embodiment):
    """The Franka hand: the canonical gripper, so the offset is the identity."""

    config_class = PandaGripperConfig
    robot = "panda"

    @property
    def tcp_offset(self) -> Pose:
        return Pose()


class RobotiqGripper(Embodiment):
    """A Robotiq 2F-85-like gripper: longer TCP, optional mount yaw, boxy fingers and housing."""

    config_class = RobotiqGripperConfig
    robot = "panda"  # mounted on the Panda's flange

    @property
    def tcp_offset(self) -> Pose:
        c = self.config
        yaw = np.deg2rad(c.mount_yaw_deg)
        rot = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
        return Pose.from_rt(rot, [0.0, 0.0, c.tcp_length - PANDA_HAND_TCP_LENGTH])

    def finger_geometry(self) -> list[CollisionObject]:
        """Housing, two finger links with pads and two knuckles, as boxes in this gripper's TCP
        frame (z towards the fingertips, y the closing direction); sizes follow the 2F-85's
        published outline (85 mm stroke, ~75 mm deep housing)."""
        c = self.config
        flange_z = -c.tcp_length
        half_gap = 0.5 * c.opening

        def box(name, centre, half):
            return CollisionObject(name, Pose.from_rt(None, centre), box_half_extents=np.array(half))

        shapes = [
            # coupling + housing: from the flange to 0.09 m below it
            box("robotiq_housing", [0.0, 0.0, flange_z + 0.045], [0.0325, 0.0425, 0.045]),
        ]
        for side, sign in (("left", 1.0), ("right", -1.0)):
            shapes.append(
                box(f"robotiq_{side}_knuckle", [0.0, sign * (half_gap + 0.018), -0.058], [0.011, 0.018, 0.014])
            )
            shapes.append(
                box(f"robotiq_{side}_finger", [0.0, sign * (half_gap + 0.006), -0.0215], [0.011, 0.006, 0.0325])
            )
        return shapes


class FetchGripper(Embodiment):
    """Fetch's own parallel gripper. Its TCP frame `gripper_link` approaches along x and closes
    along y; the canonical TCP (approach z, closing y) sits on that x axis as far behind the
    fingertips as the Panda's does (9.5 mm), so a grasp learned with the Panda holds an object
    as deep between Fetch's fingers. Collision checks use the Fetch model's own finger meshes."""

    config_class = FetchGripperConfig
    robot = "fetch"

    @property
    def tcp_offset(self) -> Pose:
        # columns: the canonical x, y, z axes in gripper_link's frame (x_c = -z, y_c = y, z_c = x)
        rot = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
        depth = FETCH_FINGERTIP_PAST_GRIPPER_LINK - PANDA_FINGERTIP_PAST_TCP
        return Pose.from_rt(rot, [depth, 0.0, 0.0])

    def grasps(self, canonical_tcp: Pose, base: Pose) -> list[Pose]:
        """The grasp tipped away from the base by `grasp_tilt_deg`, by half that, as learned,
        then tipped towards the base by half and by the whole. Fetch's top-down reach ends about
        5 cm nearer than the Panda's (docs/simulation.md); tipping the fingertips 20 degrees away
        from the base moves the stretch it reaches about 11 cm further out, its near end too, so
        a tool that reaches out and pulls something back to the robot may need another tip."""
        tilt = np.deg2rad(self.config.grasp_tilt_deg)
        if tilt == 0.0:
            return [canonical_tcp]
        return [
            tip_about_closing_axis(canonical_tcp, base, tilt),
            tip_about_closing_axis(canonical_tcp, base, 0.5 * tilt),
            canonical_tcp,
            tip_about_closing_axis(canonical_tcp, base, -0.5 * tilt),
            tip_about_closing_axis(canonical_tcp, base, -tilt),
        ]


def tip_about_closing_axis(canonical_tcp: Pose, base: Pose, tilt: float) -> Pose:
    """Each waypoint turned about its own closing axis (canonical y, through the TCP) so that
    the approach axis (z) tips by up to `tilt` rad towards the horizontal direction from `base`
    to the grasp's last waypoint. The angle scales with how far the tip direction (x) lies along
    that direction: a closing axis that points at the base gets none."""
    mats = canonical_tcp.matrix.reshape(-1, 4, 4)
    away = mats[-1, :3, 3] - base.translation
    away[2] = 0.0
    if np.linalg.norm(away) < 1e-9:
        return canonical_tcp
    away /= np.linalg.norm(away)
    out = mats.copy()
    for i, m in enumerate(mats):
        angle = tilt * float(m[:3, 0] @ away)  # turning about y moves z towards x
        c, s = np.cos(angle), np.sin(angle)
        out[i, :3, :3] = m[:3, :3] @ np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    return Pose(out.reshape(canonical_tcp.matrix.shape))
