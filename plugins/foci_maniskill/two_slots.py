"""`FociEitherSlot-v1`: put a block into either of two identical slots.

The slots are two square pockets, side by side, in one fixed frame of walls standing on the
table (no floor: a block in a pocket rests on the table). Either pocket counts, so demos that
use both are equally right, and a goal head that averages them sends the block onto the wide
wall between the pockets, which fails. Every shape is a box that collides and renders alike (as
in articulated.py). Importing this module registers the env with ManiSkill.
"""

from __future__ import annotations

import numpy as np
import sapien
import torch
from mani_skill.utils.registration import register_env

from .articulated import _TableArticulationEnv
from .ring_hook import _box, _pose, boxes_actor

BLOCK_HALF = (0.02, 0.02, 0.03)  # a 4 x 4 x 6 cm block standing on its square end
BLOCK_COLOR = [0.85, 0.15, 0.15, 1.0]
SLOT_OFFSET = 0.08  # each pocket's centre from the frame's centre, along the frame's local y
SLOT_HALF = 0.032  # half the pocket's inner side (6.4 cm: a 4 cm block fits it at any yaw)
WALL = 0.015  # wall thickness
WALL_HEIGHT = 0.03
SLOTS_COLOR = [0.25, 0.45, 0.75, 1.0]
REST_LINEAR = 0.02  # m/s: the block is still


def slot_boxes() -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
    """(centre, half size) of the frame's walls in its frame (origin on the table at its centre):
    two long walls along y, two end walls and the wall between the pockets."""
    c, p, w, z = SLOT_OFFSET, SLOT_HALF, WALL, WALL_HEIGHT / 2
    length = c + p + w  # half the frame's length
    divider = c - p  # half the wall between the pockets
    return (
        [((0.0, s * (c + p + w / 2), z), (p, w / 2, z)) for s in (1, -1)]
        + [((s * (p + w / 2), 0.0, z), (w / 2, length, z)) for s in (1, -1)]
        + [((0.0, 0.0, z), (p, divider, z))]
    )


def slot_centres_local() -> list[np.ndarray]:
    """The two pockets' centres on the table, in the frame's frame."""
    return [np.array([0.0, s * SLOT_OFFSET, 0.0]) for s in (1, -1)]


def slot_holding(block: np.ndarray, slots: np.ndarray) -> int | None:
    """The index of the pocket the block (4x4 world pose) stands in, else None."""
    local = np.linalg.inv(slots) @ block
    x, y, z = local[:3, 3]
    if z > WALL_HEIGHT:  # on top of a wall, not in a pocket
        return None
    for i, centre in enumerate(slot_centres_local()):
        if abs(x - centre[0]) < SLOT_HALF and abs(y - centre[1]) < SLOT_HALF:
            return i
    return None


@register_env("FociEitherSlot-v1", max_episode_steps=500)
class EitherSlotEnv(_TableArticulationEnv):
    """Put the block into either slot.

    Actors: `block` (free; 4 x 4 x 6 cm, standing) and `slots` (kinematic: a 9.4 x 28 cm frame of
    3 cm walls holding two 6.4 cm square pockets 16 cm apart).

    Randomised per seed: the frame's centre at x in [-0.02, 0.06], y in [-0.04, 0.04], its long
    axis along world y turned by up to 20 deg; the block at x in [-0.22, -0.15], y in
    [-0.1, 0.1], any yaw. `expert_choice` (uniform in [0, 1), drawn last, so the scene does not
    depend on it) is for the scripted expert only: which pocket it fills.
    Success: the block stands in either pocket, not held and still.
    """

    def _load_scene(self, options: dict):
        self._load_table()
        builder = self.scene.create_actor_builder()
        _box(builder, (0.0, 0.0, 0.0), BLOCK_HALF, BLOCK_COLOR, friction=1.0)
        builder.initial_pose = sapien.Pose(p=[-0.18, 0.0, BLOCK_HALF[2]])
        self.block = builder.build(name="block")
        self.slots = boxes_actor(self.scene, slot_boxes(), SLOTS_COLOR, [0.02, 0.0, 0.0], "slots", kinematic=True)
        self.expert_choice = 0.0

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        with torch.device(self.device):
            self.table_scene.initialize(env_idx)
            sx, sy = self._uniform(-0.02, 0.06), self._uniform(-0.04, 0.04)
            self.slots.set_pose(_pose(sx, sy, 0.0, np.deg2rad(self._uniform(-20.0, 20.0))))
            bx, by = self._uniform(-0.22, -0.15), self._uniform(-0.1, 0.1)
            self.block.set_pose(_pose(bx, by, BLOCK_HALF[2], self._uniform(0.0, np.pi / 2)))
            self.block.set_linear_velocity(torch.zeros((1, 3)))
            self.block.set_angular_velocity(torch.zeros((1, 3)))
            self.expert_choice = self._uniform(0.0, 1.0)

    def evaluate(self):
        block = self.block.pose.to_transformation_matrix()[0].cpu().numpy()
        slots = self.slots.pose.to_transformation_matrix()[0].cpu().numpy()
        slot = slot_holding(block, slots)
        still = bool(torch.linalg.norm(self.block.linear_velocity[0]) <= REST_LINEAR)
        held = bool(self.agent.is_grasping(self.block)[0])
        return {
            "slot": torch.tensor([-1 if slot is None else slot]),
            "success": torch.tensor([slot is not None and still and not held]),
        }
