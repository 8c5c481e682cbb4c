"""Open the drawer, put a cube inside, close it: Foci's own FociDrawerPut-v1, the drawer of
FociOpenDrawer-v1 (`foci_maniskill.articulated`) with a cube on the table beside it.

Three interactions in one episode, articulated and rigid in turn: the drawer pulled out along
its slide, the cube carried into it, the drawer pushed back in with the cube riding on its
floor. Importing this module registers `FociDrawerPut-v1` with ManiSkill.
"""

from __future__ import annotations

import numpy as np
import sapien
import torch
from mani_skill.utils.building import actors
from mani_skill.utils.registration import register_env
from mani_skill.utils.structs.pose import Pose

from .articulated import CABINET_WIDTH, GAP, PANEL, OpenDrawerEnv

CUBE_HALF_SIZE = 0.02
CUBE_COLOR = [0.1, 0.6, 0.2, 1.0]
CLOSED_FRACTION = 0.15  # "closed": open by at most 15 % of the travel (3 cm at scale 1)


@register_env("FociDrawerPut-v1", max_episode_steps=1500)
class DrawerPutEnv(OpenDrawerEnv):
    """The cabinet and drawer of FociOpenDrawer-v1 and a 4 cm cube.

    Randomised per seed: the cabinet as in FociOpenDrawer-v1; the cube's centre x in
    [-0.16, -0.06], y in [-0.20, -0.12] (to the robot's right, away from the drawer's sweep), its
    yaw in [0, 90) deg. The expert's own choices follow the seed too (`expert_*`): where along
    the open drawer's floor and how far across it puts the cube.
    Success: the cube lies on the drawer's floor inside its walls, not held, and the drawer is
    closed to at most 15 % of its travel.
    """

    def _load_scene(self, options: dict):
        super()._load_scene(options)
        self.cube_half_size = torch.tensor([self.object_scale * CUBE_HALF_SIZE] * 3)
        self.cube = actors.build_cube(
            self.scene,
            half_size=self.object_scale * CUBE_HALF_SIZE,
            color=CUBE_COLOR,
            name="cube",
            initial_pose=sapien.Pose(p=[-0.1, -0.15, CUBE_HALF_SIZE]),
        )
        self.expert_place_along = 0.5
        self.expert_place_across = 0.0

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        super()._initialize_episode(env_idx, options)
        with torch.device(self.device):
            x = self._uniform(-0.16, -0.06)
            y = self._uniform(-0.20, -0.12)
            yaw = self._uniform(0.0, np.pi / 2)
            half = float(self.cube_half_size[0])
            self.cube.set_pose(
                Pose.create_from_pq(
                    p=torch.tensor([[x, y, half]]),
                    q=torch.tensor([[np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]], dtype=torch.float32),
                )
            )
            # of the floor the open drawer shows outside the cabinet: how far from its front
            self.expert_place_along = self._uniform(0.4, 0.6)
            self.expert_place_across = self._uniform(-0.03, 0.03)  # m, off the drawer's middle

    def drawer_floor_local(self) -> tuple[np.ndarray, np.ndarray]:
        """The inside of the drawer in its link's frame: the (low, high) corners of the box above
        its floor and within its walls."""
        d = self.cabinet_half_depth
        front_t, wall = 0.012, 0.008  # the drawer's front and its walls and floor (articulated.py)
        inner_w = self.object_scale * CABINET_WIDTH / 2 - PANEL - GAP - wall
        z0 = PANEL + GAP + wall
        back_x = -d + PANEL + GAP + wall
        return np.array([back_x, -inner_w, z0]), np.array([d - front_t, inner_w, z0 + 0.08])

    def evaluate(self):
        drawer = self.drawer.pose.to_transformation_matrix()[0].cpu().numpy()
        cube = self.cube.pose.p[0].cpu().numpy()
        local = (np.linalg.inv(drawer) @ np.append(cube, 1.0))[:3]
        low, high = self.drawer_floor_local()
        inside = bool(np.all(local >= low) and np.all(local <= high))
        held = bool(self.agent.is_grasping(self.cube)[0])
        opening = self.drawer_opening
        closed = opening <= CLOSED_FRACTION * self.drawer_travel
        success = closed & torch.tensor([inside and not held], device=closed.device)
        return {"opening": opening, "cube_inside": torch.tensor([inside]), "success": success}
