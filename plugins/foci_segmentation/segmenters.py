"""The three segmenters: PELT change points (`pelt`), fixed windows (`fixed`), none (`none`).

Every one returns one `InteractionSegment` per subtask with t_goal = the subtask's end (see
`subtasks`), and differs only in t_start.
"""

from __future__ import annotations

from foci_core.parts.interfaces import Segmenter
from foci_core.types import Demo, InteractionSegment, TaskSpec

from .changepoints import detect_change_points
from .config import FixedConfig, PeltConfig, WholeSubtaskConfig
from .signals import DemoSignals, SubtaskSignals, subtask_signals
from .subtasks import SubtaskWindow, subtask_windows


def _segment(
    task: TaskSpec, window: SubtaskWindow, t_start: int, change_points: list[int], segmenter: str
) -> InteractionSegment:
    sub = task.subtasks[window.index]
    return InteractionSegment(
        subtask_index=window.index,
        kind=sub.kind,
        source=sub.source,
        target=sub.target,
        instruction=sub.instruction,
        t_start=int(t_start),
        t_goal=int(window.goal),
        change_points=[int(c) for c in change_points],
        segmenter=segmenter,
    )


class PeltSegmenter(Segmenter):
    """Interaction onset = the last PELT (RBF kernel) change point of [v, w, d] at least
    `min_frames` before t_g.

    Rule when no change point is found (after the retry at a lower penalty, see `PeltConfig`):
    the segment starts at the window's start, i.e. it is the whole subtask.
    """

    config_class = PeltConfig

    def change_points(self, signals: SubtaskSignals) -> list[int]:
        """Change points of one subtask, as demo frame indices."""
        c = self.config
        local = detect_change_points(
            signals.stacked,
            c.penalty,
            min_size=c.min_size,
            jump=c.jump,
            backend=c.backend,
            short_window=c.short_window,
            retry_factor=c.retry_factor,
            retry_min_frames=c.retry_min_frames,
        )
        return [signals.start + k for k in local]

    def segment(self, demo: Demo, task: TaskSpec) -> list[InteractionSegment]:
        kinematics = DemoSignals.of(demo)
        segments = []
        for window in subtask_windows(demo, task):
            points = self.change_points(subtask_signals(demo, task, window, kinematics))
            # a demo's arm decelerates to rest before the gripper event; a change point there
            # would leave a segment of a few frames that shows none of the interaction
            # (at least 1 frame: with min_frames 0 this is the paper's "before t_g")
            before = [p for p in points if window.goal - p >= max(self.config.min_frames, 1)]
            segments.append(_segment(task, window, max(before, default=window.start), points, "pelt"))
        return segments


class FixedSegmenter(Segmenter):
    """The last N frames before each subtask's end (cut at the previous subtask's end)."""

    config_class = FixedConfig

    def segment(self, demo: Demo, task: TaskSpec) -> list[InteractionSegment]:
        n = self.config.frames
        return [_segment(task, w, max(w.goal - n, w.start), [], f"fixed{n}") for w in subtask_windows(demo, task)]


class WholeSubtaskSegmenter(Segmenter):
    """No segmentation: each segment is the whole subtask, from the previous subtask's end."""

    config_class = WholeSubtaskConfig

    def segment(self, demo: Demo, task: TaskSpec) -> list[InteractionSegment]:
        return [_segment(task, w, w.start, [], "none") for w in subtask_windows(demo, task)]
