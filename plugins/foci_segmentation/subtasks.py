"""Where each subtask ends (t_g) and the window of frames its segment is searched in.

t_g comes from the demo's recorded `subtask_ends` when they fit the task; otherwise from the
gripper: a "close" ("open") subtask ends at the last frame before the gripper closes (opens), as
the simulator records it, the last subtask without an event at the demo's end. Subtask i is searched in
[t_g(i-1), t_g(i)] (from frame 0 for the first), the way one demo is cut into GOI then OOI.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from foci_core.errors import DataFileError
from foci_core.types import Demo, TaskSpec


@dataclass(frozen=True)
class SubtaskWindow:
    index: int
    start: int  # the previous subtask's end (0 for the first)
    goal: int  # t_g, inclusive

    @property
    def frames(self) -> int:
        return self.goal - self.start + 1


def _demo_name(demo: Demo) -> str:
    return f"demo {demo.task} seed {demo.seed}"


def goals_from_gripper(demo: Demo, task: TaskSpec) -> list[int]:
    """t_g of each subtask from gripper state changes (or the demo's end)."""
    closed = np.asarray(demo.gripper_closed, dtype=bool)
    last = demo.length - 1
    goals: list[int] = []
    cursor = 0  # frames before this were used by earlier subtasks' events
    for i, sub in enumerate(task.subtasks):
        if sub.gripper_event in ("close", "open"):
            want = sub.gripper_event == "close"
            # frames j > cursor where the gripper changes into the wanted state
            changes = np.flatnonzero((closed[cursor + 1 :] == want) & (closed[cursor:-1] != want))
            if changes.size == 0:
                raise DataFileError(
                    f"{_demo_name(demo)}: subtask {i} ends when the gripper "
                    f"{'closes' if want else 'opens'}, but it never does after "
                    f"frame {cursor}"
                )
            cursor = int(cursor + 1 + changes[0])
            goals.append(cursor - 1)
            continue
        if i == len(task.subtasks) - 1:
            goals.append(last)
        else:
            raise DataFileError(
                f"{_demo_name(demo)}: subtask {i} has no gripper event and is not the "
                "last one, so its end must be recorded in the demo's subtask_ends"
            )
    return goals


def subtask_goals(demo: Demo, task: TaskSpec) -> list[int]:
    """t_g per subtask: the demo's recorded ends when consistent, else from the gripper."""
    ends = [int(e) for e in demo.subtask_ends]
    n = len(task.subtasks)
    if len(ends) == n and all(0 < e < demo.length for e in ends) and all(b > a for a, b in zip(ends, ends[1:])):
        return ends
    return goals_from_gripper(demo, task)


def subtask_windows(demo: Demo, task: TaskSpec) -> list[SubtaskWindow]:
    if demo.length < 2:
        raise DataFileError(f"{_demo_name(demo)} has {demo.length} frame(s); segmenting needs at least 2")
    goals = subtask_goals(demo, task)
    starts = [0, *goals[:-1]]
    return [SubtaskWindow(i, s, g) for i, (s, g) in enumerate(zip(starts, goals))]
