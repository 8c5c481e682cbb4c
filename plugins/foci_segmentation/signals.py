"""The segmentation signals of one subtask: v(t), w(t), d(t), each min-max normalised over the
subtask's window and stacked into S(t) (paper appendix, "Interaction Segment Identification").

- v: gripper (TCP) linear speed, metres per control step.
- w: gripper angular speed, radians per control step: the angle of R_t^T R_{t+1}, taken from the
  rotation matrices, so the quaternion double cover (q and -q) cannot produce false jumps.
- d: distance between source and target frame origins (GOI: TCP to the object to grasp; OOI: the
  held object to the target). ManiSkill's object frames sit at the objects' centres. It is
  normalised over at least `DISTANCE_SPAN` metres: a source that keeps its distance (a crank's
  knob going round its axle) wavers by the pose estimates' millimetres (2 mm for a crank arm
  registered a millimetre off its axle), which min-max alone would blow up into a full-scale
  signal with change points of its own.
Speeds are forward differences; the last frame repeats the one before it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from foci_core.geometry.relative_motion import object_track
from foci_core.geometry.se3 import Pose
from foci_core.types import Demo, TaskSpec

from .subtasks import SubtaskWindow

_FLAT = 1e-12  # a signal whose range is below this is taken as constant (normalised to 0)
DISTANCE_SPAN = 0.05  # metres: the least range the distance is normalised over


def linear_speed(poses: Pose) -> np.ndarray:
    p = poses.translation
    step = np.linalg.norm(np.diff(p, axis=0), axis=-1)
    return np.append(step, step[-1]) if step.size else np.zeros(len(p))


def angular_speed(poses: Pose) -> np.ndarray:
    r = poses.rotation
    rel = np.swapaxes(r[:-1], -1, -2) @ r[1:]
    # atan2(sin, cos) keeps precision for the tiny per-step angles where arccos(trace) does not
    vee = np.stack([rel[:, 2, 1] - rel[:, 1, 2], rel[:, 0, 2] - rel[:, 2, 0], rel[:, 1, 0] - rel[:, 0, 1]], -1)
    sin = 0.5 * np.linalg.norm(vee, axis=-1)
    cos = 0.5 * (np.trace(rel, axis1=-2, axis2=-1) - 1.0)
    step = np.arctan2(sin, cos)
    return np.append(step, step[-1]) if step.size else np.zeros(len(r))


def centroid_distance(source: Pose, target: Pose) -> np.ndarray:
    return np.linalg.norm(source.translation - target.translation, axis=-1)


def min_max(x: np.ndarray, least_span: float = 0.0) -> np.ndarray:
    """`x` scaled to [0, 1] over its range, or over `least_span` where its range is smaller."""
    lo, hi = float(np.min(x)), float(np.max(x))
    if max(hi - lo, least_span) < _FLAT:
        return np.zeros_like(x, dtype=np.float64)
    return (x - lo) / max(hi - lo, least_span)


@dataclass
class SubtaskSignals:
    """Raw and normalised signals over frames [start, goal] of one subtask."""

    subtask_index: int
    start: int
    goal: int
    linear_speed: np.ndarray  # (n,) raw
    angular_speed: np.ndarray
    distance: np.ndarray

    @property
    def frames(self) -> np.ndarray:
        return np.arange(self.start, self.goal + 1)

    @property
    def stacked(self) -> np.ndarray:
        """(n, 3) S(t) = [v~, w~, d~], each normalised to [0, 1] over the window."""
        return np.column_stack(
            [min_max(self.linear_speed), min_max(self.angular_speed), min_max(self.distance, DISTANCE_SPAN)]
        )

    @property
    def combined(self) -> np.ndarray:
        """|S(t)| / sqrt(3): one curve in [0, 1] for plots (the solver sees all three)."""
        return np.linalg.norm(self.stacked, axis=1) / np.sqrt(3.0)


@dataclass
class DemoSignals:
    """The per-frame kinematic signals of a whole demo (shared by all its subtasks)."""

    linear_speed: np.ndarray
    angular_speed: np.ndarray

    @classmethod
    def of(cls, demo: Demo) -> DemoSignals:
        return cls(linear_speed(demo.tcp_poses), angular_speed(demo.tcp_poses))


def subtask_signals(
    demo: Demo, task: TaskSpec, window: SubtaskWindow, kinematics: DemoSignals | None = None
) -> SubtaskSignals:
    kin = kinematics if kinematics is not None else DemoSignals.of(demo)
    sub = task.subtasks[window.index]
    sl = slice(window.start, window.goal + 1)
    source = object_track(demo, sub.source)[sl]
    target = object_track(demo, sub.target)[sl]
    return SubtaskSignals(
        window.index,
        window.start,
        window.goal,
        kin.linear_speed[sl].copy(),
        kin.angular_speed[sl].copy(),
        centroid_distance(source, target),
    )
