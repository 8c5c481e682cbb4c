"""`FociShapeSort-v1`: put a cross-shaped piece through the matching hole of a shape-sorter box
(as RLBench's sort_shape), built from boxes in SAPIEN.

The piece is a plus sign (two crossed bars, 6 cm across, 2 cm wide, 2.5 cm thick): thin arms,
one colour, the same turned a quarter about its vertical or turned over, so a camera across the
table grounds its turn about the vertical from a few dozen points. The sorter is a fixed,
hollow box (14 cm square, 6 cm high) whose lid has a cross-shaped hole 4 mm wider than the piece
on every side, and a square hole beside it that the piece does not fit. The piece goes through only
turned within about 7 degrees of the cross hole (or a quarter turn from it); it then drops into
the box.

Shapes: the lid is eight boxes around the holes (a convex decomposition of a plate with a cross
cut out), each added as collision and as visual with the same pose and size, so the rendered
depth lies on the collision mesh Foci reports as the object's mesh.

Randomised per seed: the sorter's centre x in [-0.06, 0.02], y in [0.10, 0.16], yaw in
[-30, 30] deg; the piece's centre x in [-0.12, -0.02], y in [-0.16, -0.08], yaw in [0, 90) deg.
Success: the piece's centre is inside the box's walls and below its lid.
"""

from __future__ import annotations

import numpy as np
import sapien
import torch
from mani_skill.utils.registration import register_env
from mani_skill.utils.structs.pose import Pose
from transforms3d.euler import euler2quat

from .articulated import _TableArticulationEnv, _yaw_pose

ARM_HALF_LENGTH, ARM_HALF_WIDTH, PIECE_HALF_THICKNESS = 0.03, 0.01, 0.0125
CLEARANCE = 0.004  # the hole is this much wider than the piece on every side
BOX_HALF = 0.07  # the sorter's outer half size
BOX_HEIGHT = 0.06  # the lid's top
LID_THICKNESS = 0.01
WALL = 0.01
CROSS_HOLE_AT = -0.02  # the cross hole's centre along the sorter's x
SQUARE_HOLE_AT, SQUARE_HOLE_HALF = 0.045, 0.012  # a square hole the piece does not fit

PIECE_COLOR = [0.95, 0.55, 0.05, 1.0]
SORTER_COLOR = [0.20, 0.35, 0.75, 1.0]


def _box(builder, center, half_size, color, density: float | None = None) -> None:
    """A box shape that collides and renders identically."""
    pose = sapien.Pose(p=list(center))
    if density is None:
        builder.add_box_collision(pose=pose, half_size=list(half_size))
    else:
        builder.add_box_collision(pose=pose, half_size=list(half_size), density=density)
    builder.add_box_visual(
        pose=pose,
        half_size=list(half_size),
        material=sapien.render.RenderMaterial(base_color=color, roughness=0.6, specular=0.3),
    )


def lid_boxes() -> list[tuple[list[float], list[float]]]:
    """(centre, half size) of the lid's boxes in the sorter's frame: the plate with a cross
    hole centred at (CROSS_HOLE_AT, 0) and a square hole at (SQUARE_HOLE_AT, 0)."""
    z, hz = BOX_HEIGHT - LID_THICKNESS / 2, LID_THICKNESS / 2
    a, b = ARM_HALF_LENGTH + CLEARANCE, ARM_HALF_WIDTH + CLEARANCE  # the cross hole's half sizes
    cx, p = CROSS_HOLE_AT, BOX_HALF
    s0, s1 = SQUARE_HOLE_AT - SQUARE_HOLE_HALF, SQUARE_HOLE_AT + SQUARE_HOLE_HALF
    out = []

    def add(x0, x1, y0, y1):
        out.append(([(x0 + x1) / 2, (y0 + y1) / 2, z], [(x1 - x0) / 2, (y1 - y0) / 2, hz]))

    add(-p, cx - a, -p, p)  # behind the cross hole
    add(cx + a, s0, -p, p)  # between the holes
    add(s1, p, -p, p)  # beyond the square hole
    add(s0, s1, -p, -SQUARE_HOLE_HALF)  # either side of the square hole
    add(s0, s1, SQUARE_HOLE_HALF, p)
    add(cx - a, cx + a, a, p)  # either side of the cross hole's x-arm, beyond its y-arm
    add(cx - a, cx + a, -p, -a)
    for sx in (1, -1):  # the four corners between the cross's arms
        for sy in (1, -1):
            x0, x1 = sorted((cx + sx * b, cx + sx * a))
            y0, y1 = sorted((sy * b, sy * a))
            add(x0, x1, y0, y1)
    return out


@register_env("FociShapeSort-v1", max_episode_steps=500)
class ShapeSortEnv(_TableArticulationEnv):
    """Put the cross-shaped piece through the sorter box's cross hole (module docstring)."""

    def _load_scene(self, options: dict):
        self._load_table()
        sorter = self.scene.create_actor_builder()
        for center, half in lid_boxes():
            _box(sorter, center, half, SORTER_COLOR)
        wall_h = (BOX_HEIGHT - LID_THICKNESS) / 2
        for s in (1, -1):
            _box(sorter, [s * (BOX_HALF - WALL / 2), 0, wall_h], [WALL / 2, BOX_HALF, wall_h], SORTER_COLOR)
            _box(sorter, [0, s * (BOX_HALF - WALL / 2), wall_h], [BOX_HALF - WALL, WALL / 2, wall_h], SORTER_COLOR)
        sorter.initial_pose = sapien.Pose(p=[0.0, 0.13, 0.0])
        self.sorter = sorter.build_kinematic(name="sorter")  # fixed; placed per episode

        piece = self.scene.create_actor_builder()
        _box(piece, [0, 0, 0], [ARM_HALF_LENGTH, ARM_HALF_WIDTH, PIECE_HALF_THICKNESS], PIECE_COLOR, density=600)
        for sy in (1, -1):  # the y-arm, either side of the x-arm (no overlapping shapes)
            _box(
                piece,
                [0, sy * (ARM_HALF_WIDTH + ARM_HALF_LENGTH) / 2, 0],
                [ARM_HALF_WIDTH, (ARM_HALF_LENGTH - ARM_HALF_WIDTH) / 2, PIECE_HALF_THICKNESS],
                PIECE_COLOR,
                density=600,
            )
        piece.initial_pose = sapien.Pose(p=[-0.07, -0.12, PIECE_HALF_THICKNESS])
        self.piece = piece.build(name="cross")
        # privileged geometry for the scripted expert, in the sorter's frame
        self.cross_hole_local = np.array([CROSS_HOLE_AT, 0.0, BOX_HEIGHT])

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        with torch.device(self.device):
            self.table_scene.initialize(env_idx)
            x, y = self._uniform(-0.06, 0.02), self._uniform(0.10, 0.16)
            self.sorter.set_pose(_yaw_pose(x, y, np.deg2rad(self._uniform(-30.0, 30.0))))
            px, py = self._uniform(-0.12, -0.02), self._uniform(-0.16, -0.08)
            yaw = np.deg2rad(self._uniform(0.0, 90.0))
            self.piece.set_pose(
                Pose.create_from_pq(
                    p=torch.tensor([[px, py, PIECE_HALF_THICKNESS]]),
                    q=torch.tensor(np.array([euler2quat(0, 0, yaw)]), dtype=torch.float32),
                )
            )
            self.piece.set_linear_velocity(torch.zeros((1, 3)))
            self.piece.set_angular_velocity(torch.zeros((1, 3)))

    def foci_swept_xy(self) -> list[np.ndarray]:
        """World xy points the piece is carried through (kept free of distractor objects)."""
        a = self.piece.pose.p[0, :2].cpu().numpy().astype(float)
        b = self.sorter.pose.p[0, :2].cpu().numpy().astype(float)
        return [a + t * (b - a) for t in np.linspace(0.0, 1.0, 6)]

    def evaluate(self):
        sorter = self.sorter.pose.to_transformation_matrix()[0]
        local = torch.linalg.inv(sorter) @ torch.cat([self.piece.pose.p[0], torch.ones(1)])
        inside = (local[:2].abs() < BOX_HALF - WALL).all() & (local[2] < BOX_HEIGHT - LID_THICKNESS)
        return {"piece_in_box": local[:3][None], "success": inside[None]}
