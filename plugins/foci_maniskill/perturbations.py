"""Scene perturbations for robustness studies: distractor objects, the table's height and the
size the task objects are built at (the scaled envs themselves are in `scaled.py`), and their
appearance (`appearance.py`).

Applied after each reset, on top of the task's own randomisation, from a generator seeded by the
episode seed, so the same seed gives the same perturbed scene. (The camera offsets live with
the camera, depth noise in `camera.py`.)
"""

from __future__ import annotations

import numpy as np
import sapien

from .appearance import Appearance
from .config import PerturbationConfig
from .lookalikes import Lookalikes

DISTRACTOR_PREFIX = "foci_distractor_"
BARRIER_PREFIX = "foci_barrier_"
_STREAM = 4_243  # keeps the distractor draws independent of the task's own randomisation
_SCALE_STREAM = 4_244
# The part of the table the arm works over (world x, y), where distractors get in the way.
TABLE_REGION = ((-0.25, 0.25), (-0.35, 0.35))


class Perturber:
    """Builds distractors once per SAPIEN scene and re-poses them (and the robot base) per episode."""

    def __init__(self, config: PerturbationConfig):
        self.config = config
        self._scene = None
        self._distractors: list[tuple[object, np.ndarray]] = []  # actor, half extents
        self._barriers: list[object] = []
        self.appearance = Appearance(config)
        self.lookalikes = Lookalikes(config.lookalike_distractors, config.distractor_clearance, TABLE_REGION)

    @property
    def active(self) -> bool:
        return (
            self.config.distractors > 0
            or self.config.table_height_offset != 0.0
            or self.scales
            or bool(self.config.barriers)
            or self.appearance.active
            or self.lookalikes.active
        )

    @property
    def rebuilds(self) -> bool:
        """Whether each episode needs a freshly built scene (its look-alikes are built into it)."""
        return self.lookalikes.active

    @property
    def scales(self) -> bool:
        """Whether the task objects are built at another size than shipped."""
        return self.config.object_scale != 1.0

    def object_scale(self, seed: int) -> float:
        """The scale of episode `seed`: the fixed factor, or a draw from [min, max] seeded by it
        (rounded to 0.1 %, so that nearby draws do not rebuild the scene for nothing)."""
        scale = self.config.object_scale
        if isinstance(scale, (int, float)):
            return float(scale)
        return round(float(np.random.default_rng([int(seed), _SCALE_STREAM]).uniform(*scale)), 3)

    def apply(
        self,
        env,
        seed: int,
        keep_away: list[tuple[np.ndarray, float]],
        objects_xy: dict[str, np.ndarray] | None = None,
        task_objects: dict[str, tuple[object, object]] | None = None,
    ) -> None:
        """Perturb the freshly reset `env`; `keep_away` are (world xy, radius) discs to leave free
        (each also gets the clearance); `objects_xy` places the barriers; `task_objects` (name ->
        (actor or link, its PhysX component)) are recoloured and copied by the look-alikes."""
        if not self.active:
            return
        rng = np.random.default_rng([int(seed), _STREAM])
        if self.config.table_height_offset:
            self._lower_robot(env)
        if self._scene is not env.scene and (self.config.distractors or self.config.barriers):
            self._build(env, np.random.default_rng([0, _STREAM]))  # a reconfigure rebuilt the scene
            self._scene = env.scene
        taken = self._place(rng, keep_away) if self.config.distractors else list(keep_away)
        if self.config.barriers:
            self._place_barriers(objects_xy or {})
        objects = task_objects or {}
        if self.appearance.active:
            self.appearance.apply(env, seed, [actor for actor, _ in objects.values()])
        if self.lookalikes.active:  # after the repaint: a look-alike copies the colour the object has now
            self.lookalikes.apply(env, seed, objects, taken)

    def _lower_robot(self, env) -> None:
        robot = env.agent.robot
        raw = robot.pose.raw_pose[0].cpu().numpy().astype(float)
        # the task has just put the base at its usual place; shift it from there
        raw[2] -= self.config.table_height_offset
        robot.set_pose(sapien.Pose(p=raw[:3], q=raw[3:]))

    def _build(self, env, rng: np.random.Generator) -> None:
        """Distractor shapes and colours are fixed per run (drawn from seed 0); where they stand
        is drawn per episode."""
        lo, hi = self.config.distractor_half_size
        self._distractors = []
        for i in range(self.config.distractors):
            # Boxes only: the collision mesh ManiSkill reports for a PhysX cylinder is turned
            # (built along z, the shape runs along x), and planners read that mesh.
            half = rng.uniform(lo, hi, size=3)
            colour = list(rng.uniform(0.15, 0.95, size=3)) + [1.0]
            builder = env.scene.create_actor_builder()
            builder.add_box_collision(half_size=half)
            builder.add_box_visual(half_size=half, material=sapien.render.RenderMaterial(base_color=colour))
            builder.initial_pose = sapien.Pose(p=[0.0, 0.6 + 0.1 * i, half[2]])  # off the work area
            actor = builder.build(name=f"{DISTRACTOR_PREFIX}{i}")
            self._distractors.append((actor, half))
        self._barriers = []
        for i, barrier in enumerate(self.config.barriers):
            builder = env.scene.create_actor_builder()
            builder.add_box_collision(half_size=barrier.half_size)
            builder.add_box_visual(
                half_size=barrier.half_size, material=sapien.render.RenderMaterial(base_color=[0.55, 0.45, 0.35, 1.0])
            )
            builder.initial_pose = sapien.Pose(p=[0.3, -0.6 - 0.1 * i, barrier.half_size[2]])
            self._barriers.append(builder.build(name=f"{BARRIER_PREFIX}{i}"))

    def _place_barriers(self, objects_xy: dict[str, np.ndarray]) -> None:
        from foci_core.errors import PluginError

        for actor, barrier in zip(self._barriers, self.config.barriers):
            missing = [n for n in barrier.between if n not in objects_xy]
            if missing:
                raise PluginError(
                    f"perturbations.barriers: the task has no object '{missing[0]}'; "
                    f"objects: {', '.join(sorted(objects_xy))}"
                )
            a, b = (np.asarray(objects_xy[n], float)[:2] for n in barrier.between)
            xy = a + barrier.fraction * (b - a)
            yaw = float(np.arctan2(*(b - a)[::-1]))  # thickness along the line, width across it
            q = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
            actor.set_pose(sapien.Pose(p=[xy[0], xy[1], barrier.half_size[2] + 1e-3], q=q))
            actor.set_linear_velocity(np.zeros(3))
            actor.set_angular_velocity(np.zeros(3))

    def _place(
        self, rng: np.random.Generator, keep_away: list[tuple[np.ndarray, float]]
    ) -> list[tuple[np.ndarray, float]]:
        taken = [(np.asarray(p, float)[:2], float(r)) for p, r in keep_away]
        (x0, x1), (y0, y1) = TABLE_REGION
        for i, (actor, half) in enumerate(self._distractors):
            footprint = float(np.linalg.norm(half[:2]))
            for _ in range(200):
                xy = rng.uniform([x0, y0], [x1, y1])
                if all(np.linalg.norm(xy - t) >= self.config.distractor_clearance + footprint + r for t, r in taken):
                    break
            else:  # no free spot: leave it off the work area rather than on a task object
                xy = np.array([0.0, 0.6 + 0.1 * i])  # where it was built, apart from the others
            yaw = rng.uniform(-np.pi, np.pi)
            q = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
            actor.set_pose(sapien.Pose(p=[xy[0], xy[1], half[2] + 1e-3], q=q))
            if hasattr(actor, "set_linear_velocity"):
                actor.set_linear_velocity(np.zeros(3))
                actor.set_angular_velocity(np.zeros(3))
            taken.append((xy, footprint))
        return taken

    @property
    def names(self) -> list[str]:
        return (
            [a.name for a, _ in self._distractors]
            + [a.name for a in self._barriers]
            + [r["name"] for r in self.lookalikes.record]
        )
