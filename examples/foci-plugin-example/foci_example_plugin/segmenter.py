"""The `last-fraction` segmenter: the last `fraction` of each subtask (between the previous
subtask's end and this one's) as its interaction segment; a simple, explainable baseline next to
PELT.
"""

from __future__ import annotations

from pydantic import Field

from foci_core.parts.config import SegmenterConfig
from foci_core.parts.interfaces import Segmenter
from foci_core.types import Demo, InteractionSegment, TaskSpec


class LastFractionConfig(SegmenterConfig):
    fraction: float = Field(0.25, gt=0.0, le=1.0, description="share of the subtask kept, from its end")


class LastFractionSegmenter(Segmenter):
    """The last fraction of each subtask as its interaction segment."""

    config_class = LastFractionConfig

    def segment(self, demo: Demo, task: TaskSpec) -> list[InteractionSegment]:
        segments = []
        previous_end = 0
        for index, (spec, t_goal) in enumerate(zip(task.subtasks, demo.subtask_ends)):
            span = t_goal - previous_end
            t_start = max(previous_end, int(round(t_goal - self.config.fraction * span)))
            segments.append(
                InteractionSegment(
                    subtask_index=index,
                    kind=spec.kind,
                    source=spec.source,
                    target=spec.target,
                    instruction=spec.instruction,
                    t_start=t_start,
                    t_goal=t_goal,
                    change_points=[],
                    segmenter="last-fraction",
                )
            )
            previous_end = t_goal
        return segments
