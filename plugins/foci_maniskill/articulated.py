"""Two articulated ManiSkill tasks built from boxes: open a drawer, turn a tap.

PartNet-Mobility assets cannot be downloaded here, so both objects are procedural articulations
with a fixed root link (the cabinet, the tap base) and one moving link (the drawer, the lever).
Importing this module registers `FociOpenDrawer-v1` and `FociTurnTap-v1` with ManiSkill.

Geometry is in metres. Every shape is a box added both as collision and as visual with the same
pose and size, so the rendered depth lies on the link's collision mesh (which Foci reports as
the object's mesh). No cylinders: ManiSkill's `get_component_mesh` builds them along z while
PhysX cylinders run along x, so their reported mesh would be turned.

`object_scale` (the object-scale perturbation) scales the bodies: the cabinet, the drawer and its
travel; the tap's foot, column, hub and lever length. What the hand holds keeps its size (the
handle bar, its posts and standoff; the lever's section), as handles are sized to hands.

Layout: the Foci front camera looks from +x (the far side of the table) towards the robot base
at x = -0.615. A drawer front facing the robot would face away from that camera, so the cabinet
stands to the robot's left (+y) with its drawer front facing the middle of the table and turned
20-45 deg towards the camera: the camera sees the front and the handle, and the Panda pulls the
drawer across the table, within easy reach.
"""

from __future__ import annotations

import numpy as np
import sapien
import sapien.physx as physx
import torch
from mani_skill.agents.robots import Panda
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import sapien_utils
from mani_skill.utils.registration import register_env
from mani_skill.utils.scene_builder.table import TableSceneBuilder
from mani_skill.utils.structs.pose import Pose
from transforms3d.euler import euler2quat

from .scaled import ObjectScale

ROBOT_BASE = [-0.615, 0.0, 0.0]  # ManiSkill's usual Panda base on the table scene

# ---------------------------------------------------------------------------------- drawer
CABINET_DEPTH, CABINET_WIDTH, CABINET_HEIGHT = 0.24, 0.26, 0.14  # outer size (x front, y, z)
PANEL = 0.012  # cabinet wall thickness
GAP = 0.005  # clearance between drawer and cabinet walls
DRAWER_TRAVEL = 0.20  # prismatic joint range [0, travel]
DRAWER_SUCCESS_FRACTION = 0.6  # "open" means at least 60 % of the travel (0.12 m at scale 1)
# Bar centre in front of the drawer front: the open inner finger (2.6 cm thick, 4-6.6 cm from
# the TCP) fits between the bar and the front.
HANDLE_STANDOFF = 0.075
HANDLE_LENGTH, HANDLE_THICKNESS = 0.13, 0.02  # square bar along the front
HANDLE_POST = 0.014  # square posts holding the bar, at +-HANDLE_POST_Y
HANDLE_POST_Y = 0.05
# Near the top of the front: the hand of a top-down grasp (3.7 cm above the TCP) then clears
# the cabinet's top panel, which it overhangs.
HANDLE_HEIGHT = CABINET_HEIGHT - 0.02

# ---------------------------------------------------------------------------------- tap
TAP_FOOT = (0.09, 0.09, 0.012)  # foot plate (x, y, z)
TAP_COLUMN_HALF_WIDTH, TAP_COLUMN_TOP = 0.018, 0.11  # square column
TAP_HUB_HALF_WIDTH, TAP_HUB_HEIGHT = 0.02, 0.02
TAP_PIVOT_HEIGHT = TAP_COLUMN_TOP + TAP_HUB_HEIGHT / 2  # the lever turns about a vertical axis here
LEVER_LENGTH, LEVER_WIDTH, LEVER_HEIGHT = 0.12, 0.022, 0.018  # from the axis along the link's +x
LEVER_GRASP_RADIUS = 0.085  # where the expert holds the lever, from the axis
TAP_LIMITS = (-0.35, 2.0)  # rad; turning is counter-clockwise seen from above (+z)
TAP_SUCCESS_TURN = np.pi / 3  # 60 deg from the episode's start angle, counter-clockwise
TAP_START_JITTER = 0.15  # rad, the lever's start angle in [-0.15, 0.15]

WOOD = [0.62, 0.45, 0.30, 1.0]
DRAWER_COLOR = [0.85, 0.78, 0.62, 1.0]
METAL = [0.75, 0.75, 0.78, 1.0]
RED = [0.8, 0.15, 0.12, 1.0]


def _material(color):
    return sapien.render.RenderMaterial(base_color=color, roughness=0.6, specular=0.3)


def _add_box(link, center, half_size, color, friction: float | None = None) -> None:
    """A box shape that collides and renders identically."""
    pose = sapien.Pose(p=list(center))
    mat = physx.PhysxMaterial(friction, friction, 0.0) if friction is not None else None
    link.add_box_collision(pose=pose, half_size=list(half_size), material=mat)
    link.add_box_visual(pose=pose, half_size=list(half_size), material=_material(color))


def _yaw_pose(x: float, y: float, yaw: float) -> Pose:
    return Pose.create_from_pq(
        p=torch.tensor([[x, y, 0.0]]), q=torch.tensor(np.array([euler2quat(0, 0, yaw)]), dtype=torch.float32)
    )


class _TableArticulationEnv(ObjectScale, BaseEnv):
    """Shared set-up: the table scene, the Panda at ManiSkill's usual pose, cameras, CPU sim."""

    SUPPORTED_ROBOTS = ["panda"]
    SUPPORTED_REWARD_MODES = ["sparse", "none"]  # sparse: the success flag of evaluate()
    agent: Panda

    def __init__(self, *args, robot_uids="panda", robot_init_qpos_noise=0.02, **kwargs):
        self.robot_init_qpos_noise = robot_init_qpos_noise
        super().__init__(*args, robot_uids=robot_uids, **kwargs)

    @property
    def _default_sensor_configs(self):
        pose = sapien_utils.look_at(eye=[0.3, 0, 0.6], target=[-0.1, 0, 0.1])
        return [CameraConfig("base_camera", pose, 128, 128, np.pi / 2, 0.01, 100)]

    @property
    def _default_human_render_camera_configs(self):
        pose = sapien_utils.look_at([0.6, 0.7, 0.6], [0.0, 0.0, 0.35])
        return CameraConfig("render_camera", pose, 512, 512, 1, 0.01, 100)

    def _load_agent(self, options: dict):
        super()._load_agent(options, sapien.Pose(p=ROBOT_BASE))

    def _load_table(self) -> None:
        self.table_scene = TableSceneBuilder(env=self, robot_init_qpos_noise=self.robot_init_qpos_noise)
        self.table_scene.build()

    def _uniform(self, low: float, high: float) -> float:
        """One draw from the episode RNG (seeded by reset(seed)); the env is single and on CPU."""
        return float(self._batched_episode_rng[0].uniform(low, high))

    def _get_obs_extra(self, info: dict):
        return dict(tcp_pose=self.agent.tcp.pose.raw_pose)


@register_env("FociOpenDrawer-v1", max_episode_steps=500)
class OpenDrawerEnv(_TableArticulationEnv):
    """Pull a drawer out of a fixed cabinet by its bar handle.

    Articulation `cabinet`: root link `cabinet` (fixed; bottom, top, two sides, back: open at
    the front, its frame at the bottom centre with +x out of the front) and link `drawer` on a
    prismatic joint along +x, range [0, 0.20] m, with damping and friction. The drawer's tray,
    front and bar handle are one link (one Foci object).

    Randomised per seed: cabinet centre x in [-0.15, -0.09], y in [0.28, 0.33]; yaw so that the
    front faces -y turned 20-45 deg towards +x; the drawer starts 0-1.5 cm open.
    Success: the drawer is open by at least 60 % of its travel (0.12 m at scale 1).
    """

    def _load_scene(self, options: dict):
        self._load_table()
        builder = self.scene.create_articulation_builder()
        builder.initial_pose = sapien.Pose(p=[-0.12, 0.30, 0.0])

        cabinet = builder.create_link_builder()
        cabinet.set_name("cabinet")
        k = self.object_scale
        d, w, h, t = k * CABINET_DEPTH / 2, k * CABINET_WIDTH / 2, k * CABINET_HEIGHT, PANEL
        self.drawer_travel = k * DRAWER_TRAVEL
        self.cabinet_half_depth = d
        handle_height = h - (CABINET_HEIGHT - HANDLE_HEIGHT)  # as far below the top as shipped
        _add_box(cabinet, [0, 0, t / 2], [d, w, t / 2], WOOD)  # bottom
        _add_box(cabinet, [0, 0, h - t / 2], [d, w, t / 2], WOOD)  # top
        for side in (1, -1):
            _add_box(cabinet, [0, side * (w - t / 2), h / 2], [d, t / 2, h / 2 - t], WOOD)
        _add_box(cabinet, [-d + t / 2, 0, h / 2], [t / 2, w - t, h / 2 - t], WOOD)  # back

        drawer = builder.create_link_builder(cabinet)
        drawer.set_name("drawer")
        inner_w = w - t - GAP  # half width of the drawer
        z0, z1 = t + GAP, h - t - GAP  # drawer bottom and front top
        front_t = 0.012
        back_x = -d + t + GAP
        tray_h = 0.7 * (z1 - z0)  # the tray's walls are lower than the front
        _add_box(
            drawer,
            [(back_x + d - front_t) / 2, 0, z0 + 0.004],
            [(d - front_t - back_x) / 2, inner_w, 0.004],
            DRAWER_COLOR,
        )  # tray floor
        for side in (1, -1):
            _add_box(
                drawer,
                [(back_x + d - front_t) / 2, side * (inner_w - 0.004), z0 + tray_h / 2],
                [(d - front_t - back_x) / 2, 0.004, tray_h / 2],
                DRAWER_COLOR,
            )
        _add_box(drawer, [back_x + 0.004, 0, z0 + tray_h / 2], [0.004, inner_w - 0.008, tray_h / 2], DRAWER_COLOR)
        _add_box(drawer, [d - front_t / 2, 0, (z0 + z1) / 2], [front_t / 2, inner_w, (z1 - z0) / 2], DRAWER_COLOR)
        # Bar handle fused into the drawer link: a bar along y on two posts, with grippy contact.
        bar_x = d + HANDLE_STANDOFF
        _add_box(
            drawer,
            [bar_x, 0, handle_height],
            [HANDLE_THICKNESS / 2, HANDLE_LENGTH / 2, HANDLE_THICKNESS / 2],
            METAL,
            friction=1.0,
        )
        post_len = HANDLE_STANDOFF - HANDLE_THICKNESS / 2
        for side in (1, -1):
            _add_box(
                drawer,
                [d + post_len / 2, side * HANDLE_POST_Y, handle_height],
                [post_len / 2, HANDLE_POST / 2, HANDLE_POST / 2],
                METAL,
            )
        drawer.set_joint_name("drawer_slide")
        drawer.set_joint_properties(
            type="prismatic",
            limits=[[0.0, self.drawer_travel]],
            pose_in_parent=sapien.Pose(),
            pose_in_child=sapien.Pose(),
            friction=0.3,
            damping=8.0,
        )

        self.cabinet_articulation = builder.build(name="cabinet", fix_root_link=True)
        self.cabinet = self.cabinet_articulation.links_map["cabinet"]
        self.drawer = self.cabinet_articulation.links_map["drawer"]
        # Privileged geometry for the scripted expert, in the drawer link's frame.
        self.handle_center_local = np.array([bar_x, 0.0, handle_height])
        self.drawer_axis_local = np.array([1.0, 0.0, 0.0])

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        with torch.device(self.device):
            self.table_scene.initialize(env_idx)
            x = self._uniform(-0.15, -0.09)
            y = self._uniform(0.28, 0.33)
            yaw = -np.pi / 2 + np.deg2rad(self._uniform(20.0, 45.0))  # front's outward normal
            self.cabinet_articulation.set_pose(_yaw_pose(x, y, yaw))
            opening = self._uniform(0.0, 0.015)
            self.cabinet_articulation.set_qpos(torch.tensor([[opening]], dtype=torch.float32))
            self.cabinet_articulation.set_qvel(torch.zeros((1, 1)))

    def foci_swept_xy(self) -> list[np.ndarray]:
        """World xy points the drawer and its handle pass through when pulled fully open (kept
        free of distractor objects)."""
        pose = self.drawer.pose.to_transformation_matrix()[0].cpu().numpy()
        front = self.cabinet_half_depth + HANDLE_STANDOFF
        return [
            (pose @ np.array([front + s, y, 0.0, 1.0]))[:2]
            for s in np.linspace(0.0, self.drawer_travel, 5)
            for y in (-HANDLE_LENGTH / 2, HANDLE_LENGTH / 2)
        ]

    @property
    def drawer_opening(self) -> torch.Tensor:
        return self.cabinet_articulation.get_qpos()[:, 0]

    def evaluate(self):
        opening = self.drawer_opening
        return {"opening": opening, "success": opening >= DRAWER_SUCCESS_FRACTION * self.drawer_travel}


@register_env("FociTurnTap-v1", max_episode_steps=500)
class TurnTapEnv(_TableArticulationEnv):
    """Turn a tap's lever counter-clockwise (seen from above) by at least 60 degrees.

    Articulation `tap`: root link `tap_base` (fixed: foot plate, square column, spout) and link
    `tap_handle` (square hub and a 12 cm lever) on a revolute joint about the vertical
    axis at the column's top (z = 0.12), range [-0.35, 2.0] rad, with damping and friction.
    At joint angle 0 the lever points along the base's +x.

    Randomised per seed: base centre x in [-0.12, -0.04], y in [-0.16, -0.08] (to the robot's
    right, clear of the hand's start pose in the camera's view); base yaw in [-20, 20] deg (the
    lever starts pointing roughly along +x, away from the robot, and turns towards +y); start
    angle in [-0.15, 0.15] rad.
    Success: the lever is at least 60 deg counter-clockwise of its start angle.
    """

    def _load_scene(self, options: dict):
        self._load_table()
        builder = self.scene.create_articulation_builder()
        builder.initial_pose = sapien.Pose(p=[-0.08, -0.12, 0.0])

        base = builder.create_link_builder()
        base.set_name("tap_base")
        k = self.object_scale
        fx, fy, fz = (k * v / 2 for v in TAP_FOOT)
        _add_box(base, [0, 0, fz], [fx, fy, fz], METAL)
        column_top, pivot_height = k * TAP_COLUMN_TOP, k * TAP_PIVOT_HEIGHT
        column_half = (column_top - 2 * fz) / 2
        _add_box(base, [0, 0, 2 * fz + column_half], [k * TAP_COLUMN_HALF_WIDTH] * 2 + [column_half], METAL)
        # Spout towards the base's -y, below the lever and outside its sweep.
        _add_box(base, [0, -0.045 * k, 0.075 * k], [0.012 * k, 0.03 * k, 0.01 * k], METAL)

        handle = builder.create_link_builder(base)
        handle.set_name("tap_handle")
        self.lever_length = k * LEVER_LENGTH
        _add_box(handle, [0, 0, 0], [k * TAP_HUB_HALF_WIDTH] * 2 + [k * TAP_HUB_HEIGHT / 2], RED)
        _add_box(
            handle,
            [self.lever_length / 2, 0, 0],
            [self.lever_length / 2, LEVER_WIDTH / 2, LEVER_HEIGHT / 2],
            RED,
            friction=1.0,
        )
        # SAPIEN revolute joints turn about the joint frame's x axis: put that axis on +z.
        x_to_z = euler2quat(0, -np.pi / 2, 0)
        handle.set_joint_name("tap_hinge")
        handle.set_joint_properties(
            type="revolute",
            limits=[list(TAP_LIMITS)],
            pose_in_parent=sapien.Pose(p=[0, 0, pivot_height], q=x_to_z),
            pose_in_child=sapien.Pose(q=x_to_z),
            friction=0.05,
            damping=0.5,
        )

        self.tap = builder.build(name="tap", fix_root_link=True)
        self.tap_base = self.tap.links_map["tap_base"]
        self.tap_handle = self.tap.links_map["tap_handle"]
        self.start_angle = torch.zeros(1)
        # Privileged geometry for the scripted expert, in the handle link's frame.
        self.lever_grasp_local = np.array([k * LEVER_GRASP_RADIUS, 0.0, 0.0])

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        with torch.device(self.device):
            self.table_scene.initialize(env_idx)
            x = self._uniform(-0.12, -0.04)
            y = self._uniform(-0.16, -0.08)
            yaw = np.deg2rad(self._uniform(-20.0, 20.0))
            self.tap.set_pose(_yaw_pose(x, y, yaw))
            start = self._uniform(-TAP_START_JITTER, TAP_START_JITTER)
            self.tap.set_qpos(torch.tensor([[start]], dtype=torch.float32))
            self.tap.set_qvel(torch.zeros((1, 1)))
            self.start_angle = torch.tensor([start], dtype=torch.float32)

    def foci_swept_xy(self) -> list[np.ndarray]:
        """World xy points the lever's tip passes through over its whole range."""
        pose = self.tap_base.pose.to_transformation_matrix()[0].cpu().numpy()
        return [
            (pose @ np.array([self.lever_length * np.cos(a), self.lever_length * np.sin(a), 0.0, 1.0]))[:2]
            for a in np.linspace(TAP_LIMITS[0], TAP_LIMITS[1], 8)
        ]

    @property
    def tap_angle(self) -> torch.Tensor:
        return self.tap.get_qpos()[:, 0]

    def evaluate(self):
        turned = self.tap_angle - self.start_angle.to(self.tap_angle.device)
        return {"turned": turned, "success": turned >= TAP_SUCCESS_TURN}
