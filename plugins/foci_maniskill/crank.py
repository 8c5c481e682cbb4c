"""A crank to turn one full turn about its axle: Foci's own FociCrankTurn-v1, built from boxes
like the drawer and the tap (`foci_maniskill.articulated`, whose table scene it shares).

Articulation `crank`: root link `crank_base` (fixed: foot plate and square column), link
`crank_arm` (a hub and a flat arm) on a revolute joint about the vertical axle at the column's
top, and link `crank_knob` (an upright square post) on a second revolute joint at the arm's end,
also vertical and free, as on a real crank: the hand holds the knob and keeps its orientation
while the arm goes round under it. The axle is unwrapped (its angle counts whole turns), so the
success check reads how far the crank has advanced, not where it points.

Its end pose equals its start pose: a static goal cannot do it; the waypoints must carry the
circle. Importing this module registers `FociCrankTurn-v1` with ManiSkill.
"""

from __future__ import annotations

import numpy as np
import sapien
import torch
from mani_skill.utils.registration import register_env
from transforms3d.euler import euler2quat

from .articulated import METAL, RED, WOOD, _add_box, _TableArticulationEnv, _yaw_pose

CRANK_FOOT = (0.10, 0.10, 0.012)  # foot plate (x, y, z)
CRANK_COLUMN_HALF_WIDTH, CRANK_COLUMN_TOP = 0.016, 0.06
CRANK_ARM_HALF_THICKNESS, CRANK_ARM_HALF_WIDTH = 0.007, 0.013
CRANK_HUB_HALF_WIDTH = 0.02
CRANK_RADIUS = 0.08  # axle to knob
# The knob: a square post standing on the arm's end, sized to a hand (kept under object_scale).
KNOB_HALF_WIDTH, KNOB_HEIGHT = 0.011, 0.06
KNOB_GAP = 0.002  # between the arm's top and the knob's foot: only the joint joins them
KNOB_GRASP_BELOW_TOP = 0.018  # where the expert's TCP holds the post
CRANK_SUCCESS_TURN = 2 * np.pi  # one full turn, counter-clockwise seen from above (+z)
KNOB_COLOR = [0.15, 0.35, 0.75, 1.0]


def _x_to_z() -> list[float]:
    """SAPIEN revolute joints turn about the joint frame's x axis: this puts that axis on +z."""
    return list(euler2quat(0, -np.pi / 2, 0))


@register_env("FociCrankTurn-v1", max_episode_steps=800)
class CrankTurnEnv(_TableArticulationEnv):
    """Turn a crank counter-clockwise (seen from above) by at least one full turn.

    Randomised per seed: base centre x in [-0.12, -0.05], y in [-0.14, -0.08] (to the robot's
    right, clear of the hand's start pose in the camera's view); base yaw in [-30, 30] deg; the
    arm's start angle in [-pi, pi); the knob's turn on the arm in [-pi/4, pi/4] (it spins freely).
    The expert's own choices follow the seed too (`expert_*`): how high above the knob it
    approaches, how far past one turn it goes, how fine its arc is, and which way round its
    fingers take the post.
    Success: the axle has advanced by at least 360 deg from its start angle.
    """

    def _load_scene(self, options: dict):
        self._load_table()
        builder = self.scene.create_articulation_builder()
        builder.initial_pose = sapien.Pose(p=[-0.08, -0.11, 0.0])
        k = self.object_scale

        base = builder.create_link_builder()
        base.set_name("crank_base")
        fx, fy, fz = (k * v / 2 for v in CRANK_FOOT)
        _add_box(base, [0, 0, fz], [fx, fy, fz], WOOD)
        column_top = k * CRANK_COLUMN_TOP
        column_half = (column_top - 2 * fz) / 2
        _add_box(base, [0, 0, 2 * fz + column_half], [k * CRANK_COLUMN_HALF_WIDTH] * 2 + [column_half], METAL)

        arm = builder.create_link_builder(base)
        arm.set_name("crank_arm")
        self.crank_radius = k * CRANK_RADIUS
        t = CRANK_ARM_HALF_THICKNESS
        _add_box(arm, [0, 0, 0], [k * CRANK_HUB_HALF_WIDTH] * 2 + [t], RED)
        _add_box(
            arm,
            [self.crank_radius / 2, 0, 0],
            [self.crank_radius / 2 + CRANK_ARM_HALF_WIDTH, CRANK_ARM_HALF_WIDTH, t],
            RED,
        )
        axle_height = column_top + t
        arm.set_joint_name("crank_axle")
        arm.set_joint_properties(
            type="revolute_unwrapped",
            limits=[[-np.inf, np.inf]],
            pose_in_parent=sapien.Pose(p=[0, 0, axle_height], q=_x_to_z()),
            pose_in_child=sapien.Pose(q=_x_to_z()),
            friction=0.02,
            damping=0.08,
        )

        knob = builder.create_link_builder(arm)
        knob.set_name("crank_knob")
        _add_box(
            knob, [0, 0, KNOB_HEIGHT / 2], [KNOB_HALF_WIDTH, KNOB_HALF_WIDTH, KNOB_HEIGHT / 2], KNOB_COLOR, friction=1.0
        )
        knob.set_joint_name("crank_knob_spin")
        knob.set_joint_properties(
            type="revolute_unwrapped",
            limits=[[-np.inf, np.inf]],
            pose_in_parent=sapien.Pose(p=[self.crank_radius, 0, t + KNOB_GAP], q=_x_to_z()),
            pose_in_child=sapien.Pose(q=_x_to_z()),
            friction=0.0,
            damping=0.002,
        )

        self.crank = builder.build(name="crank", fix_root_link=True)
        self.crank_base = self.crank.links_map["crank_base"]
        self.crank_arm = self.crank.links_map["crank_arm"]
        self.crank_knob = self.crank.links_map["crank_knob"]
        self.axle_height = axle_height
        self.start_angle = torch.zeros(1)
        # Privileged geometry for the scripted expert, in the knob link's frame.
        self.knob_grasp_local = np.array([0.0, 0.0, KNOB_HEIGHT - KNOB_GRASP_BELOW_TOP])
        self._draw_expert_choices(np.random.default_rng(0))

    def _draw_expert_choices(self, rng) -> None:
        self.expert_approach_height = float(rng.uniform(0.05, 0.09))
        self.expert_turn = float(np.deg2rad(rng.uniform(385.0, 410.0)))
        self.expert_arc_step = float(np.deg2rad(rng.uniform(8.0, 12.0)))
        self.expert_flip_fingers = bool(rng.uniform() < 0.5)

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        with torch.device(self.device):
            self.table_scene.initialize(env_idx)
            x = self._uniform(-0.12, -0.05)
            y = self._uniform(-0.14, -0.08)
            yaw = np.deg2rad(self._uniform(-30.0, 30.0))
            self.crank.set_pose(_yaw_pose(x, y, yaw))
            start = self._uniform(-np.pi, np.pi)
            knob = self._uniform(-np.pi / 4, np.pi / 4)
            self.crank.set_qpos(torch.tensor([[start, knob]], dtype=torch.float32))
            self.crank.set_qvel(torch.zeros((1, 2)))
            self.start_angle = torch.tensor([start], dtype=torch.float32)
            self._draw_expert_choices(self._batched_episode_rng[0])

    def foci_swept_xy(self) -> list[np.ndarray]:
        """World xy points the knob passes through in a turn (kept free of distractor objects)."""
        pose = self.crank_base.pose.to_transformation_matrix()[0].cpu().numpy()
        r = self.crank_radius + KNOB_HALF_WIDTH
        return [
            (pose @ np.array([r * np.cos(a), r * np.sin(a), 0.0, 1.0]))[:2]
            for a in np.linspace(0.0, 2 * np.pi, 12, endpoint=False)
        ]

    @property
    def crank_angle(self) -> torch.Tensor:
        """The axle's angle, counting whole turns."""
        return self.crank.get_qpos()[:, 0]

    def evaluate(self):
        turned = self.crank_angle - self.start_angle.to(self.crank_angle.device)
        return {"turned": turned, "success": turned >= CRANK_SUCCESS_TURN}
