"""`FociLiftPegUpright-v1`: ManiSkill's LiftPegUpright-v1 with a coaster to stand the peg on.

LiftPegUpright-v1 has one object, the peg, and counts it standing anywhere on the table. A Foci
subtask relates its source to another object (its label is the source's path in that object's
frame), and the peg's path in its own frame is no motion at all; nothing else in the scene
says where it should end. So a coaster lies on the table beside the peg (a square plate, 8 cm
across, 1 cm high: a 2 mm plate lies within the table plane that a camera-only grounding takes
off, and no estimate of it was found): the peg is to stand on it. The peg, its randomisation
and ManiSkill's check of upright stay as shipped; success adds that the peg stands on the coaster (its centre
over the plate, within 2.5 cm of the plate's centre), at its half-length above the coaster's top.

Randomised per seed besides the peg's place: the coaster's centre 10-14 cm to the side of the peg
(towards the table's middle line; it never overlaps the lying peg), x in [-0.08, 0.02].
"""

from __future__ import annotations

import numpy as np
import sapien
import torch
from mani_skill.envs.tasks.tabletop.lift_peg_upright import LiftPegUprightEnv
from mani_skill.utils.geometry import rotation_conversions
from mani_skill.utils.registration import register_env
from mani_skill.utils.structs.pose import Pose

COASTER_HALF, COASTER_HALF_HEIGHT = 0.04, 0.005
ON_COASTER = 0.025  # m: the peg's centre this near the coaster's, across the table
COASTER_COLOR = [0.15, 0.6, 0.3, 1.0]


@register_env("FociLiftPegUpright-v1", max_episode_steps=500)
class FociLiftPegUprightEnv(LiftPegUprightEnv):
    SUPPORTED_ROBOTS = ["panda"]

    def _load_scene(self, options: dict):
        super()._load_scene(options)
        builder = self.scene.create_actor_builder()
        half = [COASTER_HALF, COASTER_HALF, COASTER_HALF_HEIGHT]
        builder.add_box_collision(half_size=half)
        builder.add_box_visual(half_size=half, material=sapien.render.RenderMaterial(base_color=COASTER_COLOR))
        builder.initial_pose = sapien.Pose(p=[0.0, 0.2, COASTER_HALF_HEIGHT])
        self.coaster = builder.build_kinematic(name="coaster")  # fixed; placed per episode

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        super()._initialize_episode(env_idx, options)
        with torch.device(self.device):
            rng = self._batched_episode_rng[0]
            peg_y = float(self.peg.pose.p[0, 1])
            side = -1.0 if peg_y > 0 else 1.0  # towards the middle line
            x, y = float(rng.uniform(-0.08, 0.02)), peg_y + side * float(rng.uniform(0.10, 0.14))
            self.coaster.set_pose(Pose.create_from_pq(p=torch.tensor([[x, y, COASTER_HALF_HEIGHT]])))

    def evaluate(self):
        q = self.peg.pose.q
        euler = rotation_conversions.matrix_to_euler_angles(rotation_conversions.quaternion_to_matrix(q), "XYZ")
        upright = torch.abs(torch.abs(euler[:, 2]) - np.pi / 2) < 0.08  # as LiftPegUpright-v1 checks it
        top = 2 * COASTER_HALF_HEIGHT
        standing = torch.abs(self.peg.pose.p[:, 2] - top - self.peg_half_length) < 0.005
        across = torch.linalg.norm(self.peg.pose.p[:, :2] - self.coaster.pose.p[:, :2], dim=1)
        return {"across": across, "success": upright & standing & (across < ON_COASTER)}
