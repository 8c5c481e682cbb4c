"""The object-scale perturbation: ManiSkill's tabletop tasks with their task objects built larger
or smaller.

Scaling from outside is not enough: each task builds its objects, places them and checks success
with its own sizes, some written as literals (StackCube's 0.02). So every task gets a subclass
here, registered as `FociScaled<Env>` (`FociScaledStackCube-v1`, ...), that takes an
`object_scale` keyword and builds, places and checks with the scaled sizes:

- tasks whose sizes are class attributes (PlaceSphere, PullCubeTool, PokeCube, PlugCharger) get
  them multiplied before the scene is built, and the task's own code does the rest;
- StackCube and StackPyramid build their cubes here at the scaled size; after the task's own
  placement the cubes are set down on the table and, when larger, spread apart about their mean
  by the scale so that they do not overlap;
- PegInsertionSide draws its peg and box sizes per episode as it does and multiplies them.

What is scaled is the objects' geometry; tolerances of the success checks (5 mm, 0.2 rad), the
goal regions and the physical clearances (the peg's 3 mm, the charger's 0.5 mm) are absolute
and stay. A scale of 1 builds exactly the shipped task. Importing this module registers the envs.
"""

from __future__ import annotations

import numpy as np
import sapien
import torch
from mani_skill.envs.tasks.tabletop.peg_insertion_side import PegInsertionSideEnv, _build_box_with_hole
from mani_skill.envs.tasks.tabletop.place_sphere import PlaceSphereEnv
from mani_skill.envs.tasks.tabletop.plug_charger import PlugChargerEnv
from mani_skill.envs.tasks.tabletop.poke_cube import PokeCubeEnv
from mani_skill.envs.tasks.tabletop.pull_cube_tool import PullCubeToolEnv
from mani_skill.envs.tasks.tabletop.stack_cube import StackCubeEnv
from mani_skill.envs.tasks.tabletop.stack_pyramid import StackPyramidEnv
from mani_skill.utils import common, sapien_utils
from mani_skill.utils.building import actors
from mani_skill.utils.registration import register_env
from mani_skill.utils.scene_builder.table import TableSceneBuilder
from mani_skill.utils.structs import Actor, Pose

CUBE_HALF = 0.02  # the half edge StackCube and StackPyramid write as a literal


def scaled_value(value, scale: float):
    """A size (number or list of numbers) times `scale`."""
    if isinstance(value, (list, tuple)):
        return [float(v) * scale for v in value]
    return float(value) * scale


class ObjectScale:
    """Mixin: keeps `object_scale` (1 = the shipped task); the task objects are built at it on
    every reconfigure. `_scaled_attributes` are class attributes multiplied before building."""

    _scaled_attributes: tuple[str, ...] = ()

    def __init__(self, *args, object_scale: float = 1.0, **kwargs):
        self.object_scale = float(object_scale)
        super().__init__(*args, **kwargs)

    def _load_scene(self, options: dict):
        for name in self._scaled_attributes:  # from the class's value, never compounding
            setattr(self, name, scaled_value(getattr(type(self), name), self.object_scale))
        super()._load_scene(options)

    def _after_reconfigure(self, options):
        super()._after_reconfigure(options)
        if self.object_scale != 1.0:
            self._keep_shipped_masses()

    def _keep_shipped_masses(self) -> None:
        """The perturbation changes geometry, not weight: each moving body keeps the mass and
        inertia it has at scale 1. At their density a 1.2 x L-tool and cube weigh 1.7 x as much,
        and the cube's drag on the hook, 20 cm from the grasp, turns the tool in the hand."""
        s = self.object_scale
        robot = self.agent.robot
        bodies = [b for a in self.scene.actors.values() for b in a._bodies]
        bodies += [
            b
            for art in self.scene.articulations.values()
            if art is not robot
            for link in art.links
            for b in link._bodies
        ]
        for body in bodies:
            if not hasattr(body, "set_mass") or getattr(body, "kinematic", False):
                continue  # static and kinematic bodies have no weight to keep
            body.set_mass(body.mass / s**3)
            body.set_inertia(body.inertia / s**5)


def _set_down_and_spread(cubes: list, half: float, scale: float) -> None:
    """Cubes on the table (centre at `half`) and, when larger than shipped, their xy offsets
    from their mean scaled, which keeps the shipped gaps between them in proportion."""
    raw = [c.pose.raw_pose.clone() for c in cubes]
    mean = torch.stack([r[:, :2] for r in raw]).mean(dim=0)
    for cube, r in zip(cubes, raw):
        r[:, :2] = mean + (r[:, :2] - mean) * max(1.0, scale)
        r[:, 2] = half
        cube.set_pose(Pose.create_from_pq(p=r[:, :3], q=r[:, 3:]))


class _ScaledCubes(ObjectScale):
    _cubes: tuple[tuple[str, list[float], list[float]], ...] = ()  # attribute, colour, build position

    def _load_scene(self, options: dict):
        half = CUBE_HALF * self.object_scale
        self.cube_half_size = common.to_tensor([half] * 3, device=self.device)
        self.table_scene = TableSceneBuilder(env=self, robot_init_qpos_noise=self.robot_init_qpos_noise)
        self.table_scene.build()
        for name, colour, position in self._cubes:
            setattr(
                self,
                name,
                actors.build_cube(
                    self.scene, half_size=half, color=colour, name=name, initial_pose=sapien.Pose(p=position)
                ),
            )

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        super()._initialize_episode(env_idx, options)  # the task's own draws, for shipped-size cubes
        _set_down_and_spread(
            [getattr(self, n) for n, _, _ in self._cubes], CUBE_HALF * self.object_scale, self.object_scale
        )


@register_env("FociScaledStackCube-v1", max_episode_steps=50)
class ScaledStackCubeEnv(_ScaledCubes, StackCubeEnv):
    _cubes = (("cubeA", [1, 0, 0, 1], [0, 0, 0.1]), ("cubeB", [0, 1, 0, 1], [1, 0, 0.1]))


@register_env("FociScaledStackPyramid-v1", max_episode_steps=250)
class ScaledStackPyramidEnv(_ScaledCubes, StackPyramidEnv):
    _cubes = (
        ("cubeA", [1, 0, 0, 1], [0, 0, 0.2]),
        ("cubeB", [0, 1, 0, 1], [1, 0, 0.2]),
        ("cubeC", [0, 0, 1, 1], [-1, 0, 0.2]),
    )


@register_env("FociScaledPlaceSphere-v1", max_episode_steps=50)
class ScaledPlaceSphereEnv(ObjectScale, PlaceSphereEnv):
    _scaled_attributes = (
        "radius",
        "inner_side_half_len",
        "short_side_half_size",
        "block_half_size",
        "edge_block_half_size",
    )


@register_env("FociScaledPullCubeTool-v1", max_episode_steps=100)
class ScaledPullCubeToolEnv(ObjectScale, PullCubeToolEnv):
    _scaled_attributes = ("cube_half_size", "cube_size", "handle_length", "hook_length", "width", "height")


@register_env("FociScaledPokeCube-v1", max_episode_steps=50)
class ScaledPokeCubeEnv(ObjectScale, PokeCubeEnv):
    _scaled_attributes = ("cube_half_size", "peg_half_width", "peg_half_length")  # not the goal region


@register_env("FociScaledPlugCharger-v1", max_episode_steps=200)
class ScaledPlugChargerEnv(ObjectScale, PlugChargerEnv):
    _scaled_attributes = ("_base_size", "_peg_size", "_peg_gap", "_receptacle_size")  # not _clearance


@register_env("FociScaledPegInsertionSide-v1", max_episode_steps=100)
class ScaledPegInsertionSideEnv(ObjectScale, PegInsertionSideEnv):
    """Peg length and section and the box drawn per episode as PegInsertionSide does, then scaled;
    the hole keeps the task's 3 mm clearance."""

    def _load_scene(self, options: dict):
        s = self.object_scale
        with torch.device(self.device):
            self.table_scene = TableSceneBuilder(self)
            self.table_scene.build()
            # the task's three draws, in its order, so a seed gives the shipped shapes at scale 1
            lengths = self._batched_episode_rng.uniform(0.085, 0.125) * s
            radii = self._batched_episode_rng.uniform(0.015, 0.025) * s
            centers = 0.5 * (lengths - radii)[:, None] * self._batched_episode_rng.uniform(-1, 1, size=(2,))

            self.peg_half_sizes = common.to_tensor(np.vstack([lengths, radii, radii])).T
            head = torch.zeros((self.num_envs, 3))
            head[:, 0] = self.peg_half_sizes[:, 0]
            self.peg_head_offsets = Pose.create_from_pq(p=head)
            hole = torch.zeros((self.num_envs, 3))
            hole[:, 1:] = common.to_tensor(centers)
            self.box_hole_offsets = Pose.create_from_pq(p=hole)
            self.box_hole_radii = common.to_tensor(radii + self._clearance)

            pegs, boxes = [], []
            for i in range(self.num_envs):
                length, radius = float(lengths[i]), float(radii[i])
                builder = self.scene.create_actor_builder()
                builder.add_box_collision(half_size=[length, radius, radius])
                for side, colour in ((1, "#EC7357"), (-1, "#EDF6F9")):  # head, tail: as the task paints them
                    material = sapien.render.RenderMaterial(
                        base_color=sapien_utils.hex2rgba(colour), roughness=0.5, specular=0.5
                    )
                    builder.add_box_visual(
                        sapien.Pose([side * length / 2, 0, 0]),
                        half_size=[length / 2, radius, radius],
                        material=material,
                    )
                builder.initial_pose = sapien.Pose(p=[0, 0, 0.1])
                builder.set_scene_idxs([i])
                peg = builder.build(f"peg_{i}")
                self.remove_from_state_dict_registry(peg)
                builder = _build_box_with_hole(self.scene, radius + self._clearance, length, length, center=centers[i])
                builder.initial_pose = sapien.Pose(p=[0, 1, 0.1])
                builder.set_scene_idxs([i])
                box = builder.build_kinematic(f"box_with_hole_{i}")
                self.remove_from_state_dict_registry(box)
                pegs.append(peg)
                boxes.append(box)
            self.peg = Actor.merge(pegs, "peg")
            self.box = Actor.merge(boxes, "box_with_hole")
            self.add_to_state_dict_registry(self.peg)
            self.add_to_state_dict_registry(self.box)


SCALED_ENV_IDS = {
    "StackCube-v1": "FociScaledStackCube-v1",
    "StackPyramid-v1": "FociScaledStackPyramid-v1",
    "PlaceSphere-v1": "FociScaledPlaceSphere-v1",
    "PullCubeTool-v1": "FociScaledPullCubeTool-v1",
    "PokeCube-v1": "FociScaledPokeCube-v1",
    "PlugCharger-v1": "FociScaledPlugCharger-v1",
    "PegInsertionSide-v1": "FociScaledPegInsertionSide-v1",
}
"""ManiSkill env -> its scaled variant. The Foci articulated envs take `object_scale` themselves."""
