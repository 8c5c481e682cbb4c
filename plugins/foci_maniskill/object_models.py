"""The task objects' models as a policy is given them (`Simulator.object_mesh`): each body's
collision mesh with its shapes' colours, in its functional frame, at this episode's size or, under
the object-scale perturbation with `object_models: shipped`, at its shipped size, with the joint
that carries it where it is a link of an articulation."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from foci_core.errors import PluginError
from foci_core.geometry.frames import express_in, frame_offset
from foci_core.geometry.se3 import Pose
from foci_core.types import Mesh

from .appearance import entity_of
from .camera import render_body_colors
from .joints import model_joint
from .sapien_bodies import physx_component


class ObjectModels:
    """What `ManiSkillSimulator` reads the models with: its task (`_task`, `_runtime`), env
    (`env`), perturbations (`config`, `_perturber`), the functional frames found at reset
    (`_object_frames`), `_actor(name)` and `_bodies()`."""

    def object_mesh(self, name: str) -> Mesh:
        """The object's model as a user would have it: this episode's object (`_instance_mesh`),
        or under the object-scale perturbation with `object_models: shipped` the object at its
        shipped size, in the functional frame found on that model. (The task's objects are
        built at the scale about their body origins, so the shipped model is the instance's
        geometry divided by it; clearances a task keeps absolute, the charger's 0.5 mm, come out
        divided too.)"""
        scale = self._model_scale()
        if scale == 1.0:
            mesh = self._instance_mesh(name)
        else:
            mesh = express_in(self._shipped_body_mesh(name, scale), self._model_frame(name, scale))
        bodies = {n: self._actor(n) for n in self._bodies()}
        joint = model_joint(name, bodies, lambda n: self._model_frame(n, scale), scale)
        return mesh if joint is None else replace(mesh, joint=joint)

    def _shipped_body_mesh(self, name: str, scale: float) -> Mesh:
        body = self._body_mesh(name)
        return Mesh(np.asarray(body.vertices) / scale, body.faces, vertex_colors=body.vertex_colors)

    def _model_frame(self, name: str, scale: float) -> Pose:
        """The functional frame of `name`'s model (as `object_mesh` gives it) in its body's frame."""
        kind = self._task.frames.get(name)
        if kind is None:
            return Pose()
        if scale == 1.0:
            return self._object_frames[name]
        return frame_offset(kind, self._shipped_body_mesh(name, scale))

    def _model_scale(self) -> float:
        """How much larger this episode's objects are than the models policies get."""
        perturbations = self.config.perturbations
        if not self._perturber.scales or perturbations.object_models == "instance":
            return 1.0
        return float(self.env.object_scale)

    def _instance_mesh(self, name: str) -> Mesh:
        """This episode's object as built, in the frame `object_poses` gives it (its functional
        frame where the task declares one): the simulator's own truth (collisions, clearances)."""
        mesh = self._body_mesh(name)
        return express_in(mesh, self._object_frames[name]) if name in self._object_frames else mesh

    def _body_mesh(self, name: str) -> Mesh:
        """The body's collision mesh with its colours, in its body frame: fixed for an episode, so
        kept until the next scene is placed (`forget_body_meshes`; sampling its colours is the
        costly part, and frames, models and checks all read it)."""
        if self._runtime is not None and name in self._task.markers:
            raise PluginError(f"'{name}' of task '{self._task.name}' is a marker: it has no body or mesh")
        component = physx_component(self._actor(name))
        cache = self.__dict__.setdefault("_body_meshes", {})
        key = (name, id(component))
        if key not in cache:
            cache[key] = (component, self._read_body_mesh(name, component))  # the component kept: its id stays its own
        return cache[key][1]

    def forget_body_meshes(self) -> None:
        self.__dict__["_body_meshes"] = {}

    def _read_body_mesh(self, name: str, component) -> Mesh:
        from mani_skill.utils.geometry.trimesh_utils import get_component_mesh

        mesh = get_component_mesh(component, to_world_frame=False)
        if mesh is None:
            raise PluginError(f"object '{name}' has no collision geometry")
        vertices = np.array(mesh.vertices, float)
        # Colours of the visual shapes (a peg's head and tail) that geometry alone cannot tell apart.
        colors = render_body_colors(entity_of(self._actor(name)), vertices, self._perturber.appearance.shipped_look)
        faces = np.array(mesh.faces, np.int64)
        for array in (vertices, faces, colors):  # shared by every reader this episode: none may edit it
            if array is not None:
                array.setflags(write=False)
        return Mesh(vertices, faces, vertex_colors=colors)
