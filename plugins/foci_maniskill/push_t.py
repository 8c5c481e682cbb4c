"""`FociPushT-v1`: ManiSkill's PushT-v1 for the Panda with its gripper, the T pushed along its
stem into the goal T drawn on the table.

ManiSkill ships PushT-v1 for `panda_stick` only (a Panda with a stick for a hand); Foci's
simulator drives an arm and a gripper, so this env runs the shipped task (its T, friction, mass,
goal drawing and its own success check: the T covers 90 % of the goal T's area) with the
Panda's hand. What changes is where things start:

- PushT-v1 starts the T at any rotation anywhere in a 20 x 30 cm box next to a fixed goal, so
  a solution turns the T with a sequence of pushes at changing contacts. A pushing subtask of
  Foci carries the object along one straight line with its orientation kept
  (`foci_policies.pushing`), and a goal drawn on the table gives a place, not a direction
  (`foci_core.perception.markers`). So here the goal T lies with its stem along world +y at a place drawn
  per episode, and the T starts turned as the goal, 24-29 cm short of it along -y (clear of
  the goal's drawing, which the camera must see whole) and up to 5 mm to either side.
- The goal T is drawn green, not grey: a grey drawing on PushT's white table has no colour of
  its own, and a camera-only grounding finds a drawn goal as a patch of the table whose colour
  is not the table's (the `model-search` grounding's markers).
- The hand starts where ManiSkill's Panda tasks start it (not the stick's pose), and the
  grey disc marking the stick's start and end zone is put out of sight below the table: its
  zone is not part of the shipped success either.

Success is ManiSkill's: `pseudo_render_intersection() >= 0.9`, recomputed against this
episode's goal.
"""

from __future__ import annotations

import numpy as np
import sapien
import torch
from mani_skill.envs.tasks.tabletop.push_t import PushTEnv
from mani_skill.utils.registration import register_env
from mani_skill.utils.structs import Pose
from transforms3d.euler import euler2quat

GOAL_X = (-0.08, 0.0)  # the goal T's origin (its centre of mass), world x range, m
GOAL_Y = (0.07, 0.11)
PUSH_DISTANCE = (0.24, 0.29)  # the T starts this far short of the goal along -y
LATERAL = 0.005  # and up to this far to either side (x)
GOAL_YAW = 0.0  # the stem along world +y, the bar on the -y side
GOAL_COLOR = [0.2, 0.65, 0.3, 1.0]


def goal_outline() -> np.ndarray:
    """The corners of the goal T's two bars in its frame (as PushT-v1 draws it, the origin at the
    T's centre of mass), metres: what of it a camera must have in view."""
    bar = [(x, y) for x in (-0.1, 0.1) for y in (-0.0625, -0.0125)]
    stem = [(x, y) for x in (-0.025, 0.025) for y in (0.0125, 0.1625)]
    return np.array([[x, y, 0.0] for x, y in bar + stem])


@register_env("FociPushT-v1", max_episode_steps=500)
class FociPushTEnv(PushTEnv):
    SUPPORTED_ROBOTS = ["panda"]

    def __init__(self, *args, robot_uids="panda", **kwargs):
        super().__init__(*args, robot_uids=robot_uids, **kwargs)

    def _load_scene(self, options: dict):
        super()._load_scene(options)
        for obj in self.goal_tee._objs:
            body = obj.find_component_by_type(sapien.render.RenderBodyComponent)
            for shape in body.render_shapes:
                for material in [p.material for p in getattr(shape, "parts", [])] or [shape.material]:
                    material.set_base_color(GOAL_COLOR)

    def _uniform(self, low: float, high: float) -> float:
        """One draw from the episode RNG (seeded by reset(seed)); the env is single and on CPU."""
        return float(self._batched_episode_rng[0].uniform(low, high))

    def _set_goal_frame(self, x: float, y: float, yaw: float) -> None:
        """The world -> goal 2D transform the shipped success check reads."""
        c, s = np.cos(yaw), np.sin(yaw)
        goal = torch.tensor([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]], dtype=torch.float32)
        self.world_to_goal_trans = torch.linalg.inv(goal).to(self.device)

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        with torch.device(self.device):
            self.table_scene.initialize(env_idx)
            gx, gy = self._uniform(*GOAL_X), self._uniform(*GOAL_Y)
            self.goal_tee.set_pose(
                Pose.create_from_pq(
                    p=torch.tensor([[gx, gy, 1e-3]]),
                    q=torch.tensor(np.array([euler2quat(0, 0, GOAL_YAW)]), dtype=torch.float32),
                )
            )
            self._set_goal_frame(gx, gy, GOAL_YAW)
            self.goal_xy = np.array([gx, gy])
            start = [gx + self._uniform(-LATERAL, LATERAL), gy - self._uniform(*PUSH_DISTANCE), 0.04 / 2 + 1e-3]
            self.tee.set_pose(
                Pose.create_from_pq(
                    p=torch.tensor([start]), q=torch.tensor(np.array([euler2quat(0, 0, GOAL_YAW)]), dtype=torch.float32)
                )
            )
            self.ee_goal_pos.set_pose(Pose.create_from_pq(p=torch.tensor([[0.0, 0.0, -1.0]])))

    def foci_swept_xy(self) -> list[np.ndarray]:
        """World xy points the T passes through on its way to the goal (kept free of distractors)."""
        tee = self.tee.pose.p[0, :2].cpu().numpy().astype(float)
        return [tee + t * (self.goal_xy - tee) + [dx, 0.0] for t in np.linspace(0, 1, 6) for dx in (-0.1, 0.1)]

    def evaluate(self):
        overlap = self.pseudo_render_intersection()
        return {"overlap": overlap, "success": overlap >= self.intersection_thresh}
