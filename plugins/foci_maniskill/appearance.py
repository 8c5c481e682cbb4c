"""Appearance perturbations (COLOSSEUM's object colour, table texture and lighting): the scene
looks different, its geometry and physics are the same.

Each is drawn anew after every reset from its own generator seeded by the episode seed, so the
same seed looks the same and turning one on leaves the others' draws alone. What a material or
light looked like as shipped is remembered the first time it is seen: a scene kept from one
episode to the next (`fresh_scene: false`) is then perturbed from its shipped look, not from the
last episode's, and the object models the simulator hands a policy keep their shipped colours
(`shipped_look`).
"""

from __future__ import annotations

import colorsys

import numpy as np
import sapien

from .config import PerturbationConfig

TABLE_ACTOR = "table-workspace"  # ManiSkill's TableSceneBuilder names its table so
_COLOUR_STREAM = 4_245
_TABLE_STREAM = 4_246
_LIGHT_STREAM = 4_247
_CHECKS = 8  # squares along each side of the table's pattern
_LIGHT_BRIGHTNESS = (0.5, 1.5)  # times the shipped light
_LIGHT_TINT = (0.8, 1.2)  # each channel on top of the brightness


def _random_colour(rng: np.random.Generator) -> list[float]:
    """A saturated colour of any hue, neither near black nor near white (linear RGB, alpha 1)."""
    r, g, b = colorsys.hsv_to_rgb(rng.uniform(0, 1), rng.uniform(0.5, 1.0), rng.uniform(0.35, 0.95))
    return [r, g, b, 1.0]


def body_materials(entity) -> list:
    """Every render material of an entity's visual shapes (a mesh shape has one per part)."""
    body = entity.find_component_by_type(sapien.render.RenderBodyComponent)
    if body is None:
        return []
    materials = []
    for shape in body.render_shapes:
        if isinstance(shape, sapien.render.RenderShapeTriangleMesh):
            materials.extend(part.material for part in shape.parts)
        else:
            materials.append(shape.material)
    return materials


def entity_of(actor_or_link):
    """The SAPIEN entity of a ManiSkill actor or articulation link (first sub-scene)."""
    o = actor_or_link._objs[0]
    return getattr(o, "entity", o)


class Appearance:
    def __init__(self, config: PerturbationConfig):
        self.config = config
        # id -> (the object, its shipped look); the object is held so that its id is not reused
        self._materials: dict[int, tuple[object, tuple[list[float], object]]] = {}
        self._lights: dict[int, tuple[object, list[float]]] = {}
        self._ambient: dict[int, tuple[object, list[float]]] = {}
        self._scene = None

    @property
    def active(self) -> bool:
        return self.config.object_colour or self.config.table_texture or self.config.lighting

    def shipped_look(self, material) -> tuple[list[float], object]:
        """(base colour, base colour texture) of `material` as shipped."""
        kept = self._materials.get(id(material))
        return kept[1] if kept is not None else (list(material.base_color), material.base_color_texture)

    def _remember(self, material) -> None:
        if id(material) not in self._materials:
            self._materials[id(material)] = (material, (list(material.base_color), material.base_color_texture))

    def apply(self, env, seed: int, task_objects: list) -> None:
        """Perturb the freshly reset `env`; `task_objects` are its task objects' actors or links."""
        if self._scene is not env.scene:  # a reconfigure built everything anew, as shipped
            self._scene = env.scene
            self._materials.clear()
            self._lights.clear()
            self._ambient.clear()
        if self.config.object_colour:
            rng = np.random.default_rng([int(seed), _COLOUR_STREAM])
            for obj in task_objects:
                for material in body_materials(entity_of(obj)):
                    self._remember(material)
                    material.base_color_texture = None
                    material.base_color = _random_colour(rng)
        if self.config.table_texture:
            self._retexture_table(env, np.random.default_rng([int(seed), _TABLE_STREAM]))
        if self.config.lighting:
            self._relight(env, np.random.default_rng([int(seed), _LIGHT_STREAM]))

    def _retexture_table(self, env, rng: np.random.Generator) -> None:
        from foci_core.errors import PluginError

        table = env.scene.actors.get(TABLE_ACTOR)
        if table is None:
            raise PluginError(f"perturbations.table_texture: this scene has no '{TABLE_ACTOR}' actor to retexture")
        a, b = (np.round(255 * np.asarray(_random_colour(rng))).astype(np.uint8) for _ in range(2))
        side = 8 * _CHECKS
        squares = (np.arange(side)[:, None] // 8 + np.arange(side)[None, :] // 8) % 2
        pattern = np.where(squares[..., None] == 0, a, b).astype(np.uint8)
        texture = sapien.render.RenderTexture2D(pattern, "R8G8B8A8Unorm", filter_mode="nearest", srgb=True)
        for material in body_materials(entity_of(table)):
            self._remember(material)
            material.base_color = [1.0, 1.0, 1.0, 1.0]
            material.base_color_texture = texture

    def _relight(self, env, rng: np.random.Generator) -> None:
        def scaled(shipped: list[float]) -> list[float]:
            factor = rng.uniform(*_LIGHT_BRIGHTNESS) * rng.uniform(*_LIGHT_TINT, size=3)
            return list(np.asarray(shipped[:3], float) * factor)

        scene = env.scene
        if id(scene) not in self._ambient:
            self._ambient = {id(scene): (scene, list(scene.ambient_light))}  # one scene at a time
        scene.ambient_light = scaled(self._ambient[id(scene)][1])
        for sub_scene in scene.sub_scenes:
            for entity in sub_scene.entities:
                for light in entity.components:
                    if not isinstance(
                        light,
                        (
                            sapien.render.RenderDirectionalLightComponent,
                            sapien.render.RenderPointLightComponent,
                            sapien.render.RenderSpotLightComponent,
                        ),
                    ):
                        continue
                    if id(light) not in self._lights:
                        self._lights[id(light)] = (light, list(light.color))
                    light.color = scaled(self._lights[id(light)][1])
