"""`FociRingOnHook-v1`: hang a square ring on a wall-less hook whose arm bends up at its tip.

The hook (one fixed body) is a foot plate, a square post and a horizontal arm that ends in a
short upturned tip. The ring (one free body) is a square frame whose hole is larger than the
tip and the arm together, so it can pass over the tip when held high, slide along the arm and
be let down onto it; its hole is smaller than the arm's length, so once down the tip holds it.
The path matters: a ring moved in a straight line to where it hangs meets the hook on the way
(the tip, coming along the arm at the hanging height; the arm itself, coming from above), as
tests/test_path_tasks_sim.py checks.

Geometry is in metres; every shape is a box that collides and renders alike (as in
articulated.py), so the rendered depth lies on the mesh Foci reports. The layout follows the
front camera (at +x, facing the robot): the post stands in front of the table's middle with
its arm pointing back towards the robot, the ring lies flat beside the hook, nearer the robot.
Importing this module registers the env with ManiSkill.
"""

from __future__ import annotations

import numpy as np
import sapien
import torch
from mani_skill.utils.registration import register_env
from mani_skill.utils.structs.pose import Pose
from sapien import physx
from transforms3d.euler import euler2quat

from .articulated import METAL, _TableArticulationEnv

# ---------------------------------------------------------------------------------- ring
RING_OUTER_HALF = 0.055  # half the square frame's outer side
RING_INNER_HALF = 0.04  # half the hole's side
RING_DEPTH = 0.016  # thickness along the ring's axis (its local z)
RING_BAR = RING_OUTER_HALF - RING_INNER_HALF  # 1.5 cm bars
RING_BAR_MID = (RING_OUTER_HALF + RING_INNER_HALF) / 2  # bar centre lines, from the ring's centre
RING_COLOR = [0.95, 0.55, 0.1, 1.0]

# ---------------------------------------------------------------------------------- hook
HOOK_FOOT = (0.045, 0.045, 0.006)  # half sizes of the foot plate
HOOK_POST_HALF = 0.011  # square post
HOOK_ARM_HEIGHT = 0.16  # the arm's centre line above the table
HOOK_ARM_HALF = 0.006  # the arm's and the tip's square section (1.2 cm)
HOOK_ARM_LENGTH = 0.10  # from the post's axis to the tip's axis, along the hook's local +x
HOOK_TIP_RISE = 0.04  # the tip stands this far above the arm's top
# The hole (8 cm) clears the tip and the arm together (1.2 + 4 cm) by 1.4 cm above and below.
HOOK_COLOR = METAL

# The ring's hanging place along the arm, in from the tip's axis: near the tip, so that the hand
# holding the ring's side bar (its palm 3.7 cm behind the fingertips) stays beyond the tip.
HANG_IN_FROM_TIP = 0.024
# Resting: the ring is still to within these (m/s, rad/s); it swings a little after it is let go.
REST_LINEAR, REST_ANGULAR = 0.02, 0.5


def _box(builder, center, half_size, color, friction: float = 0.8) -> None:
    pose = sapien.Pose(p=list(center))
    mat = physx.PhysxMaterial(friction, friction, 0.0)
    builder.add_box_collision(pose=pose, half_size=list(half_size), material=mat)
    builder.add_box_visual(
        pose=pose,
        half_size=list(half_size),
        material=sapien.render.RenderMaterial(base_color=color, roughness=0.6, specular=0.3),
    )


def ring_boxes() -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
    """(centre, half size) of the ring's four bars in its frame (ring in local x-y, axis z)."""
    m, o, i, d = RING_BAR_MID, RING_OUTER_HALF, RING_INNER_HALF, RING_DEPTH / 2
    return [((0.0, s * m, 0.0), (o, RING_BAR / 2, d)) for s in (1, -1)] + [
        ((s * m, 0.0, 0.0), (RING_BAR / 2, i, d)) for s in (1, -1)
    ]


def hook_boxes() -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
    """(centre, half size) of the hook's boxes in its frame (origin on the table under the post,
    the arm along +x)."""
    fx, fy, fz = HOOK_FOOT
    h, a, length = HOOK_ARM_HEIGHT, HOOK_ARM_HALF, HOOK_ARM_LENGTH
    post_top = h + a
    arm_end = length + a
    return [
        ((0.0, 0.0, fz), (fx, fy, fz)),
        ((0.0, 0.0, (2 * fz + post_top) / 2), (HOOK_POST_HALF, HOOK_POST_HALF, (post_top - 2 * fz) / 2)),
        ((arm_end / 2, 0.0, h), (arm_end / 2, a, a)),
        ((length, 0.0, h + a + HOOK_TIP_RISE / 2), (a, a, HOOK_TIP_RISE / 2)),
    ]


def hanging_center_local() -> np.ndarray:
    """Where the ring's centre is, in the hook's frame, when its top bar rests on the arm."""
    return np.array([HOOK_ARM_LENGTH - HANG_IN_FROM_TIP, 0.0, HOOK_ARM_HEIGHT + HOOK_ARM_HALF - RING_INNER_HALF])


def encircles_arm(ring: np.ndarray, hook: np.ndarray) -> bool:
    """Does the hook's arm (its centre line, post to tip) pass through the ring's hole? `ring`
    and `hook` are 4x4 world poses."""
    rel = np.linalg.inv(ring) @ hook  # the hook in the ring's frame
    start = rel[:3, :3] @ np.array([0.0, 0.0, HOOK_ARM_HEIGHT]) + rel[:3, 3]
    along = rel[:3, 0] * HOOK_ARM_LENGTH
    if abs(along[2]) < 1e-9:  # the arm lies in the ring's plane
        return False
    t = -start[2] / along[2]  # where the arm's line crosses the ring's plane
    if not 0.0 < t < 1.0:
        return False
    cross = start + t * along
    return bool(max(abs(cross[0]), abs(cross[1])) < RING_INNER_HALF)


def boxes_actor(scene, boxes, color, position, name: str, kinematic: bool = False):
    """One actor made of `boxes` ((centre, half size) pairs, in its frame) in `color`, first
    placed at `position`; `kinematic`: moved only by the episode's set-up, never by contact."""
    builder = scene.create_actor_builder()
    for center, half in boxes:
        _box(builder, center, half, color)
    builder.initial_pose = sapien.Pose(p=list(position))
    return builder.build_kinematic(name=name) if kinematic else builder.build(name=name)


def _pose(x: float, y: float, z: float, yaw: float) -> Pose:
    return Pose.create_from_pq(
        p=torch.tensor([[x, y, z]], dtype=torch.float32),
        q=torch.tensor(np.array([euler2quat(0, 0, yaw)]), dtype=torch.float32),
    )


@register_env("FociRingOnHook-v1", max_episode_steps=500)
class RingOnHookEnv(_TableArticulationEnv):
    """Hang the ring on the hook's arm.

    Actors: `ring` (free; 11 cm square frame, 8 cm hole, 1.6 cm thick) and `hook` (kinematic: foot
    plate, 16 cm post, 10 cm arm at 16 cm height pointing along the hook's +x, tip rising 4 cm).

    Randomised per seed: the post at x in [0.08, 0.13], y in [-0.05, 0.05], the arm pointing back
    towards the robot turned by up to 20 deg; the ring flat on the table, to the hook's left or
    right by 8-16 cm, at x in [-0.2, -0.13] (nearer the robot than the tip), any yaw.
    `expert_choice` (uniform in [0, 1), drawn last, so the scene does not depend on it) is for
    the scripted expert only.
    Success: the arm passes through the ring's hole, the ring's centre below the arm, the ring
    not held and at rest.
    """

    def _load_scene(self, options: dict):
        self._load_table()
        self.ring = boxes_actor(self.scene, ring_boxes(), RING_COLOR, [-0.15, 0.15, RING_DEPTH / 2], "ring")
        self.hook = boxes_actor(self.scene, hook_boxes(), HOOK_COLOR, [0.03, 0.0, 0.0], "hook", kinematic=True)
        self.expert_choice = 0.0

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        with torch.device(self.device):
            self.table_scene.initialize(env_idx)
            hx, hy = self._uniform(0.08, 0.13), self._uniform(-0.05, 0.05)
            hook_yaw = np.pi + np.deg2rad(self._uniform(-20.0, 20.0))
            self.hook.set_pose(_pose(hx, hy, 0.0, hook_yaw))
            side = 1.0 if self._uniform(0.0, 1.0) < 0.5 else -1.0
            rx, ry = self._uniform(-0.2, -0.13), hy + side * self._uniform(0.08, 0.16)
            ring_yaw = self._uniform(0.0, np.pi / 2)
            self.ring.set_pose(_pose(rx, ry, RING_DEPTH / 2, ring_yaw))
            self.ring.set_linear_velocity(torch.zeros((1, 3)))
            self.ring.set_angular_velocity(torch.zeros((1, 3)))
            self.expert_choice = self._uniform(0.0, 1.0)

    def foci_swept_xy(self) -> list[np.ndarray]:
        """Where the ring passes: from beyond the hook's tip along the arm (kept free of distractors)."""
        hook = self.hook.pose.to_transformation_matrix()[0].cpu().numpy()
        return [(hook @ np.array([x, 0.0, 0.0, 1.0]))[:2] for x in np.linspace(0.0, HOOK_ARM_LENGTH + 0.1, 6)]

    def evaluate(self):
        ring = self.ring.pose.to_transformation_matrix()[0].cpu().numpy()
        hook = self.hook.pose.to_transformation_matrix()[0].cpu().numpy()
        on_arm = encircles_arm(ring, hook) and ring[2, 3] < HOOK_ARM_HEIGHT
        still = bool(
            torch.linalg.norm(self.ring.linear_velocity[0]) <= REST_LINEAR
            and torch.linalg.norm(self.ring.angular_velocity[0]) <= REST_ANGULAR
        )
        held = bool(self.agent.is_grasping(self.ring)[0])
        return {"on_arm": torch.tensor([on_arm]), "success": torch.tensor([on_arm and still and not held])}
