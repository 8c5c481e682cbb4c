"""CubeOnCoaster-v1: ManiSkill's StackCube table with a red cube and a flat blue coaster."""

import sapien
import torch
from mani_skill.envs.tasks.tabletop.stack_cube import StackCubeEnv
from mani_skill.envs.utils import randomization
from mani_skill.utils.building import actors
from mani_skill.utils.registration import register_env
from mani_skill.utils.scene_builder.table import TableSceneBuilder
from mani_skill.utils.structs.pose import Pose

CUBE_HALF = 0.02
COASTER_HALF = (0.05, 0.05, 0.006)  # 10 x 10 cm, 1.2 cm thick
ON_COASTER_XY = 0.03  # success: the cube's centre this close to the coaster's (in xy)


@register_env("CubeOnCoaster-v1", max_episode_steps=100)
class CubeOnCoasterEnv(StackCubeEnv):
    def _load_scene(self, options: dict):
        self.table_scene = TableSceneBuilder(env=self, robot_init_qpos_noise=self.robot_init_qpos_noise)
        self.table_scene.build()
        self.cube = actors.build_cube(
            self.scene, half_size=CUBE_HALF, color=[1, 0, 0, 1], name="cube", initial_pose=sapien.Pose(p=[0, 0, 0.1])
        )
        self.coaster = actors.build_box(
            self.scene,
            half_sizes=list(COASTER_HALF),
            color=[0.1, 0.2, 0.9, 1],
            name="coaster",
            initial_pose=sapien.Pose(p=[1, 0, 0.1]),
        )

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        with torch.device(self.device):
            b = len(env_idx)
            self.table_scene.initialize(env_idx)
            sampler = randomization.UniformPlacementSampler(bounds=[[-0.12, -0.2], [0.08, 0.2]], batch_size=b)
            for actor, half_z, radius in ((self.coaster, COASTER_HALF[2], 0.075), (self.cube, CUBE_HALF, 0.03)):
                xyz = torch.zeros((b, 3))
                xyz[:, :2], xyz[:, 2] = sampler.sample(radius, 100, verbose=False), half_z
                q = randomization.random_quaternions(b, lock_x=True, lock_y=True, lock_z=False)
                actor.set_pose(Pose.create_from_pq(p=xyz, q=q))

    def evaluate(self):
        offset = self.cube.pose.p - self.coaster.pose.p
        on_top = (torch.linalg.norm(offset[..., :2], axis=1) <= ON_COASTER_XY) & (
            torch.abs(offset[..., 2] - CUBE_HALF - COASTER_HALF[2]) <= 0.005
        )
        grasped = self.agent.is_grasping(self.cube)
        static = self.cube.is_static(lin_thresh=1e-2, ang_thresh=0.5)
        return {"success": on_top & static & ~grasped, "is_cube_grasped": grasped}

    def _get_obs_extra(self, info: dict):
        return dict(tcp_pose=self.agent.tcp.pose.raw_pose)
