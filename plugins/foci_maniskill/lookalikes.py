"""The `lookalike_distractors` perturbation: loose objects that look like a task object, to try a
grounding that finds objects by their looks (COLOSSEUM's distractors differ from everything;
these do not).

Each look-alike copies one task object (drawn per episode from those at most 30 cm long made
of primitive shapes): either its shape in another colour (every collision shape copied, standing
as the object stands, painted a hue far from the object's), or its colour in another shape (a
sphere as wide as the object's middle extent; a box for a sphere). They alternate, the first a
shape copy, so that any two hold one of each. They are built anew in each episode's freshly
built scene (the simulator rebuilds it when this is on) and stand on the work area as far from
the task objects, their paths and each other as the distractors do; where the drawn object's
copy finds no such spot the next object's is tried, and where none does (open-drawer's cabinet
leaves no room, peg-insertion often not) it stands off the work area, out of the way. Each
episode's are recorded in its notes (`Simulator.episode_notes`: what each copies, what it
shares, its shape, colour and xy).
"""

from __future__ import annotations

import colorsys
from typing import Any

import numpy as np
import sapien

from foci_core.errors import PluginError

from .appearance import body_materials, entity_of

LOOKALIKE_PREFIX = "foci_lookalike_"
_STREAM = 4_248  # keeps the look-alike draws independent of everything else seeded by the episode
_MAX_EXTENT = 0.3  # objects longer than this (m) are not copied: they would not stand loose beside the others
_HUE_AWAY = (0.3, 0.7)  # another colour: the object's hue turned this far round the circle
_SPOTS = 200  # tries at a free spot for a look-alike


def _shapes(component) -> list:
    getter = getattr(component, "get_collision_shapes", None)
    return list(getter() if getter else component.collision_shapes)


def _copyable(component) -> bool:
    kinds = (
        sapien.physx.PhysxCollisionShapeBox,
        sapien.physx.PhysxCollisionShapeSphere,
        sapien.physx.PhysxCollisionShapeCapsule,
        sapien.physx.PhysxCollisionShapeCylinder,
    )
    shapes = _shapes(component)
    return bool(shapes) and all(isinstance(s, kinds) for s in shapes)


def _add_shape(builder, shape, material) -> None:
    """The collision shape `shape` and a visual of it in `material`, at its local pose."""
    pose = shape.local_pose
    if isinstance(shape, sapien.physx.PhysxCollisionShapeBox):
        builder.add_box_collision(pose, half_size=shape.half_size)
        builder.add_box_visual(pose, half_size=shape.half_size, material=material)
    elif isinstance(shape, sapien.physx.PhysxCollisionShapeSphere):
        builder.add_sphere_collision(pose, radius=shape.radius)
        builder.add_sphere_visual(pose, radius=shape.radius, material=material)
    elif isinstance(shape, sapien.physx.PhysxCollisionShapeCapsule):
        builder.add_capsule_collision(pose, radius=shape.radius, half_length=shape.half_length)
        builder.add_capsule_visual(pose, radius=shape.radius, half_length=shape.half_length, material=material)
    else:
        builder.add_cylinder_collision(pose, radius=shape.radius, half_length=shape.half_length)
        builder.add_cylinder_visual(pose, radius=shape.radius, half_length=shape.half_length, material=material)


def _other_colour(rng: np.random.Generator, colour: np.ndarray) -> list[float]:
    """A saturated colour whose hue is far from `colour`'s (any hue where `colour` is grey)."""
    h, s, v = colorsys.rgb_to_hsv(*np.clip(colour[:3], 0.0, 1.0))
    hue = (h + rng.uniform(*_HUE_AWAY)) % 1.0 if s > 0.2 else rng.uniform(0.0, 1.0)
    r, g, b = colorsys.hsv_to_rgb(hue, rng.uniform(0.6, 1.0), rng.uniform(0.5, 0.95))
    return [r, g, b, 1.0]


class Lookalikes:
    def __init__(self, count: int, clearance: float, region: tuple[tuple[float, float], tuple[float, float]]):
        self.count = int(count)
        self.clearance = float(clearance)
        self.region = region  # world (x, y) ranges where they stand
        self.record: list[dict[str, Any]] = []

    @property
    def active(self) -> bool:
        return self.count > 0

    def apply(
        self, env, seed: int, objects: dict[str, tuple[object, object]], taken: list[tuple[np.ndarray, float]]
    ) -> list[tuple[np.ndarray, float]]:
        """Build and place this episode's look-alikes of `objects` (task name -> (actor or link,
        its PhysX component)) in the freshly built `env`, clear of the (world xy, radius) discs
        `taken`; returns `taken` with their own footprints added."""
        from mani_skill.utils.geometry.trimesh_utils import get_component_mesh

        sources = []
        for name, (obj, component) in objects.items():
            mesh = get_component_mesh(component, to_world_frame=False)
            if mesh is None or not _copyable(component):
                continue
            if float(np.max(np.ptp(np.asarray(mesh.vertices), axis=0))) <= _MAX_EXTENT:
                sources.append((name, obj, component, np.asarray(mesh.vertices, float)))
        if not sources:
            raise PluginError(
                f"perturbations.lookalike_distractors: no task object of this task ({', '.join(objects)}) "
                f"is a loose body of boxes, spheres, capsules or cylinders at most {_MAX_EXTENT} m long to copy"
            )
        rng = np.random.default_rng([int(seed), _STREAM])
        taken = list(taken)
        self.record = []
        for i in range(self.count):
            like = "shape" if i % 2 == 0 else "colour"
            # the drawn object first; where it finds no free spot (a long one), the next that does
            designs = [self._design(rng, like, *sources[k]) for k in rng.permutation(len(sources))]
            for design in designs:
                spot = self._spot(rng, taken, design["corners"])
                if spot is not None:
                    break
            else:  # no free spot for any: off the work area, not on a task object
                design, spot = designs[0], np.array([0.0, -0.6 - 0.15 * i])
            corners = design["corners"]
            builder = env.scene.create_actor_builder()
            design["add"](builder)
            builder.initial_pose = sapien.Pose(
                p=[spot[0], spot[1], -float(np.min(corners[:, 2])) + 1e-3], q=design["rotation"].q
            )
            actor = builder.build(name=f"{LOOKALIKE_PREFIX}{i}")
            actor.set_linear_velocity(np.zeros(3))
            actor.set_angular_velocity(np.zeros(3))
            taken.append((spot, float(np.max(np.linalg.norm(corners[:, :2], axis=1)))))
            self.record.append(
                {
                    "name": actor.name,
                    "like": design["like"],
                    "same": like,  # what it shares with the object: its shape or its colour
                    "shape": design["shape"],
                    "colour": [round(float(c), 3) for c in design["paint"][:3]],
                    "xy": [round(float(v), 4) for v in spot],
                }
            )
        return taken

    @staticmethod
    def _design(rng: np.random.Generator, like: str, name: str, obj, component, vertices: np.ndarray) -> dict:
        """What a look-alike of `name` sharing its `like` ("shape" or "colour") is: how to build
        it, its rotation (a random turn about the vertical; a copy as its object stands) and its
        points turned by it (for its foot and footprint)."""
        materials = body_materials(entity_of(obj))
        colour = np.asarray(materials[0].base_color if materials else [0.5, 0.5, 0.5, 1.0], float)
        yaw = float(rng.uniform(-np.pi, np.pi))
        rotation = sapien.Pose(q=[np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
        shapes = _shapes(component)
        if like == "shape":
            paint = _other_colour(rng, colour)
            material = sapien.render.RenderMaterial(base_color=paint)

            def add(builder) -> None:
                for shape in shapes:
                    _add_shape(builder, shape, material)

            rotation = rotation * sapien.Pose(q=obj.pose.raw_pose[0].cpu().numpy().astype(float)[3:])
            local, made = vertices, "copy"
        else:
            paint = [float(c) for c in colour[:3]] + [1.0]
            material = sapien.render.RenderMaterial(base_color=paint)
            extents = np.sort(np.ptp(vertices, axis=0))
            if len(shapes) == 1 and isinstance(shapes[0], sapien.physx.PhysxCollisionShapeSphere):
                half = extents / 2.0  # a box just as wide

                def add(builder) -> None:
                    builder.add_box_collision(half_size=half)
                    builder.add_box_visual(half_size=half, material=material)

                local = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * half
                made = "box"
            else:
                radius = float(extents[1]) / 2.0  # a sphere as wide as the object's middle extent

                def add(builder) -> None:
                    builder.add_sphere_collision(radius=radius)
                    builder.add_sphere_visual(radius=radius, material=material)

                local = np.vstack([np.eye(3), -np.eye(3)]) * radius
                made = "sphere"
        corners = local @ rotation.to_transformation_matrix()[:3, :3].T
        return {"like": name, "add": add, "rotation": rotation, "corners": corners, "shape": made, "paint": paint}

    def _spot(
        self, rng: np.random.Generator, taken: list[tuple[np.ndarray, float]], corners: np.ndarray
    ) -> np.ndarray | None:
        """A free world xy on the work area for a body whose points about its centre are `corners`."""
        footprint = float(np.max(np.linalg.norm(corners[:, :2], axis=1)))
        (x0, x1), (y0, y1) = self.region
        for _ in range(_SPOTS):
            xy = rng.uniform([x0, y0], [x1, y1])
            if all(np.linalg.norm(xy - t) >= self.clearance + footprint + r for t, r in taken):
                return xy
        return None
