"""The `render-ids` grounding: each task object's points cut out of the camera's picture by the
renderer's segmentation ids. What no real camera gives: the named upper bound "w/ GT masks" (the
paper's RLBench rows), every read of it counted under the privileged reason `gt-masks`. Its
points are those of the picture read through the same depth filter as `model-search`'s, so that
under depth noise the two differ by their masks alone."""

from __future__ import annotations

from foci_core.errors import PluginError
from foci_core.parts.interfaces import Grounding
from foci_core.parts.privileged import GT_MASKS, privileged
from foci_core.types import CameraFrame, Grounded, Mesh, RobotState, TaskSpec
from foci_perception.grounding.config import DepthFilterConfig
from foci_perception.grounding.depth_filtered import DepthFiltered


class RenderIdsGrounding(DepthFiltered, Grounding):
    """The simulator's render ids (segmentation): the 'w/ GT masks' upper bound."""

    config_class = DepthFilterConfig

    def privileged_reasons(self) -> frozenset[str]:
        return frozenset({GT_MASKS})

    def ground(self, frame: CameraFrame, robot: RobotState, task: TaskSpec, models: dict[str, Mesh | None]) -> Grounded:
        if frame.segmentation is None:
            raise PluginError(
                "grounding 'render-ids': the camera frame carries no segmentation (the "
                "simulator gives none, or the demos were recorded without it); use a "
                "grounding that reads the camera alone"
            )
        with privileged(GT_MASKS):
            objects, robot_idx, scene_idx = frame.segmentation.read()
        frame = self.seen(frame)
        clouds = {name: frame.points[idx] for name, idx in objects.items()}
        colors = None if frame.colors is None else {name: frame.colors[idx] for name, idx in objects.items()}
        return Grounded(
            clouds=clouds,
            colors=colors,
            robot_cloud=None if robot_idx is None else frame.points[robot_idx],
            scene_cloud=None if scene_idx is None else frame.points[scene_idx],
        )


__all__ = ["RenderIdsGrounding"]
