"""`FociWipeBoard-v1`: wipe the whole top of a board with a sponge, built from boxes in SAPIEN.

A task whose success is the path itself: what counts is where the sponge has been, not where
it ends. The sponge (7 x 5 x 3 cm) is narrower than the board (16 x 12 cm, 1.2 cm thick), so
the wipe runs in two lanes along the board, out along one and back along the other. It ends
beside where it began: a policy that goes to the wipe's last pose, or straight from its first to
its last, wipes a strip of the board, not the board.

Coverage: the board's top is a grid of 1 cm cells; after every control step each cell under the
sponge's underside (the underside at most `WIPE_HEIGHT` above the board's top and not sunk more
than `WIPE_DEPTH` into it) counts as wiped. Success: at least `WIPED_SHARE` of the cells are.

Randomised per seed: the board's centre x in [-0.08, 0.0], y in [0.05, 0.10], yaw in [-20, 20]
deg; the sponge's centre x in [-0.12, -0.04], y in [-0.17, -0.11], yaw in [-30, 30] deg (the
two never overlap). The expert's own choices follow the seed too (`expert_*`): which lane it
wipes first, from which end, how fast, and how high above the sponge it comes down.
"""

from __future__ import annotations

import numpy as np
import sapien
import torch
from mani_skill.utils.registration import register_env
from mani_skill.utils.structs.pose import Pose
from transforms3d.euler import euler2quat

from .articulated import _TableArticulationEnv, _yaw_pose

BOARD_HALF = (0.08, 0.06, 0.006)  # x along the lanes, y across them, z
SPONGE_HALF = (0.025, 0.035, 0.015)  # x along the stroke (the fingers close across it), y across
CELL = 0.01  # the coverage grid's pitch on the board's top
WIPE_HEIGHT = 0.006  # a cell is wiped by an underside at most this far above the board's top
WIPE_DEPTH = 0.01  # or pressed at most this far into it (a sponge squashes; the sim's does not)
WIPED_SHARE = 0.9

BOARD_COLOR = [0.22, 0.30, 0.45, 1.0]
SPONGE_COLOR = [0.95, 0.80, 0.15, 1.0]


def _box_actor(scene, name: str, half, color, kinematic: bool, density: float = 1000.0):
    builder = scene.create_actor_builder()
    if kinematic:
        builder.add_box_collision(half_size=list(half))
    else:
        builder.add_box_collision(half_size=list(half), density=density)
    builder.add_box_visual(
        half_size=list(half), material=sapien.render.RenderMaterial(base_color=color, roughness=0.7, specular=0.2)
    )
    builder.initial_pose = sapien.Pose(p=[0.0, 0.0, half[2]])
    return builder.build_kinematic(name=name) if kinematic else builder.build(name=name)


def board_cells() -> np.ndarray:
    """(N, 3) centres of the coverage cells on the board's top, in the board's frame."""
    hx, hy, hz = BOARD_HALF
    xs = np.arange(-hx + CELL / 2, hx, CELL)
    ys = np.arange(-hy + CELL / 2, hy, CELL)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    return np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, hz)], axis=1)


def cells_under(sponge: np.ndarray, board: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """(N,) which `cells` (board frame) lie under the underside of the sponge at the 4x4 world
    pose `sponge`, the board at `board`, within the wiping height."""
    in_sponge = np.linalg.inv(sponge) @ board
    local = cells @ in_sponge[:3, :3].T + in_sponge[:3, 3]
    hx, hy, hz = SPONGE_HALF
    # the underside's height above each cell: the cell is at local z, the underside at -hz
    gap = -hz - local[:, 2]
    return (np.abs(local[:, 0]) <= hx) & (np.abs(local[:, 1]) <= hy) & (gap <= WIPE_HEIGHT) & (gap >= -WIPE_DEPTH)


@register_env("FociWipeBoard-v1", max_episode_steps=600)
class WipeBoardEnv(_TableArticulationEnv):
    """Wipe at least 90 % of the board's top with the sponge (module docstring)."""

    def _load_scene(self, options: dict):
        self._load_table()
        self.board = _box_actor(self.scene, "board", BOARD_HALF, BOARD_COLOR, kinematic=True)
        self.sponge = _box_actor(self.scene, "sponge", SPONGE_HALF, SPONGE_COLOR, kinematic=False, density=200.0)
        self.cells = board_cells()
        self.wiped = np.zeros(len(self.cells), bool)
        self._draw_expert_choices(np.random.default_rng(0))

    def _draw_expert_choices(self, rng) -> None:
        self.expert_first_lane = float(rng.choice([-1.0, 1.0]))  # across the board (its y)
        self.expert_from_end = float(rng.choice([-1.0, 1.0]))  # along it (its x)
        self.expert_speed = float(rng.uniform(0.04, 0.07))
        self.expert_approach_height = float(rng.uniform(0.05, 0.08))

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        with torch.device(self.device):
            self.table_scene.initialize(env_idx)
            bx, by = self._uniform(-0.08, 0.0), self._uniform(0.05, 0.10)
            board = _yaw_pose(bx, by, np.deg2rad(self._uniform(-20.0, 20.0)))
            self.board.set_pose(Pose.create_from_pq(p=board.p + torch.tensor([[0, 0, BOARD_HALF[2]]]), q=board.q))
            sx, sy = self._uniform(-0.12, -0.04), self._uniform(-0.17, -0.11)
            yaw = np.deg2rad(self._uniform(-30.0, 30.0))
            self.sponge.set_pose(
                Pose.create_from_pq(
                    p=torch.tensor([[sx, sy, SPONGE_HALF[2]]]),
                    q=torch.tensor(np.array([euler2quat(0, 0, yaw)]), dtype=torch.float32),
                )
            )
            self.sponge.set_linear_velocity(torch.zeros((1, 3)))
            self.sponge.set_angular_velocity(torch.zeros((1, 3)))
            self.wiped = np.zeros(len(self.cells), bool)
            self._draw_expert_choices(self._batched_episode_rng[0])

    def _pose(self, actor) -> np.ndarray:
        return actor.pose.to_transformation_matrix()[0].cpu().numpy().astype(float)

    def _after_control_step(self):
        super()._after_control_step()
        self.wiped |= cells_under(self._pose(self.sponge), self._pose(self.board), self.cells)

    def foci_swept_xy(self) -> list[np.ndarray]:
        """World xy points the sponge passes through (kept free of distractor objects)."""
        board = self._pose(self.board)
        corners = [(sx * BOARD_HALF[0], sy * BOARD_HALF[1]) for sx in (1, -1) for sy in (1, -1)]
        sponge = self._pose(self.sponge)[:2, 3]
        return [(board @ np.array([x, y, 0.0, 1.0]))[:2] for x, y in corners + [(0.0, 0.0)]] + [sponge]

    def evaluate(self):
        share = float(self.wiped.mean())
        return {"wiped": torch.tensor([share]), "success": torch.tensor([share >= WIPED_SHARE])}
