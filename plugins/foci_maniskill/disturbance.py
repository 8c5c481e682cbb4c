"""The `disturbance` perturbation: the world moves while the robot works.

At a stated moment of an episode (after a grasp, at a subtask's start, or at a control step) a
task object is moved on the table by a drawn shift in a random direction and turned by a drawn
yaw; an object held in the gripper is turned in the grasp instead (a slip about the fingers'
closing axis), once it is lifted 2 cm clear of where it fell due (turned on the table, the table
turns it back at the next step). The draws come from a generator seeded by the episode seed, so
a seed always gets the same disturbance, and what was done is kept for the episode's row.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from foci_core.errors import PluginError
from foci_core.geometry.se3 import Pose, matrix_to_quat
from foci_core.types import GRIPPER, TaskSpec

from .config import DisturbanceConfig

_STREAM = 4_245  # independent of the task's own draws and of the other perturbations
# tries to find a spot where the moved object keeps this far from the other task objects (m)
_TRIES = 50
_CLEARANCE = 0.01
# a slip waits until the held object is this far above where it was grasped: turned while it
# still rests on the table, it is pushed back level by the table at the next step (m)
_LIFT = 0.02


def _yaw(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _about_axis(axis: np.ndarray, angle: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return Rotation.from_rotvec(axis * angle).as_matrix()


class Disturber:
    """Applies one configured disturbance per episode; `step_done` is called after every control
    step with what happened at it, `notes` says what was done."""

    def __init__(self) -> None:
        self.config: DisturbanceConfig | None = None
        self._rng = np.random.default_rng(0)
        self._task: TaskSpec | None = None
        self._closes = 0  # grasps so far
        self._events = 0  # gripper events so far (each ends a subtask that has one)
        self.record: dict[str, Any] | None = None
        self.waiting: float | None = None  # a slip due: the held object's height when it fell due

    @property
    def active(self) -> bool:
        return self.config is not None

    def begin(self, task: TaskSpec, seed: int, config: DisturbanceConfig | None) -> None:
        """A new episode, with the recipe's disturbance as it is now."""
        self.config = config
        self._task = task
        self._rng = np.random.default_rng([int(seed), _STREAM])
        self._closes = self._events = 0
        self.record = None
        self.waiting = None
        if self.active and self.config.object not in ("target", "source") and self.config.object not in task.objects:
            raise PluginError(
                f"perturbations.disturbance.object: task '{task.name}' has no object "
                f"'{self.config.object}'; use target, source or one of: {', '.join(task.objects)}"
            )

    def _under_way(self) -> int:
        """The index of the subtask under way: the first whose gripper event has not happened."""
        done = 0
        for index, subtask in enumerate(self._task.subtasks):
            if subtask.gripper_event in ("open", "close"):
                if done == self._events:
                    return index
                done += 1
        return len(self._task.subtasks) - 1

    def due(self, step: int, event: str | None) -> bool:
        """Whether the disturbance falls now: after control step `step`, at which the gripper
        finished `event` ("close" / "open") or none."""
        if not self.active or self.record is not None:
            return False
        c = self.config
        if event is not None:
            self._events += 1
            self._closes += event == "close"
        if self.waiting is not None:
            return True
        if c.when == "step":
            return step >= c.step
        if c.when == "grasp":
            return event == "close" and self._closes == c.step + 1
        # segment_start: subtask `step` starts when the gripper event before it has finished
        return event is not None and self._under_way() == c.step

    def apply(
        self,
        step: int,
        actor_of: Callable[[str], Any],
        pose_of: Callable[[str], Pose],
        held: Callable[[str], bool],
        tcp: Pose,
        others: dict[str, Pose],
    ) -> None:
        """Move (or, held, turn in the grasp) the named object now."""
        c = self.config
        index = self._under_way()
        subtask = self._task.subtasks[index]
        name = {"target": subtask.target, "source": subtask.source}.get(c.object, c.object)
        record: dict[str, Any] = {"when": c.when, "step": int(step), "subtask": index, "object": name}
        if name == GRIPPER:
            self.record = {**record, "done": "nothing: the subtask's source is the gripper"}
            return
        before = pose_of(name)
        if self.waiting is not None:
            if not held(name):
                self.record = {**record, "done": "nothing: released before it was lifted"}
                self.waiting = None
                return
            if before.translation[2] < self.waiting + _LIFT:
                return
            self.waiting = None
        elif held(name):
            self.waiting = float(before.translation[2])  # turned once it is off the table
            return
        yaw = float(self._rng.uniform(*c.yaw_deg)) * float(self._rng.choice([-1.0, 1.0]))
        if held(name):
            # a slip: turned about the fingers' closing axis (the TCP's y), through the TCP,
            # once the object is lifted
            turn = np.eye(4)
            turn[:3, :3] = _about_axis(tcp.rotation[:, 1], np.radians(yaw))
            turn[:3, 3] = tcp.translation - turn[:3, :3] @ tcp.translation
            after = Pose(turn) @ before
            record.update(done="slip", yaw_deg=round(yaw, 3))
        else:
            distance = float(self._rng.uniform(*c.shift))
            after, heading = before, 0.0
            for _ in range(_TRIES):
                heading = float(self._rng.uniform(-np.pi, np.pi))
                m = before.matrix.copy()
                m[:3, :3] = _yaw(np.radians(yaw)) @ m[:3, :3]
                m[:2, 3] += distance * np.array([np.cos(heading), np.sin(heading)])
                after = Pose(m)
                if all(
                    np.linalg.norm(after.translation[:2] - p.translation[:2]) > _CLEARANCE + 0.03
                    for n, p in others.items()
                    if n != name
                ):
                    break
            record.update(
                done="moved",
                shift_m=round(distance, 4),
                heading_deg=round(float(np.degrees(heading)), 2),
                yaw_deg=round(yaw, 3),
            )
        _set_pose(actor_of(name), after @ before.inv())
        moved = after.translation - before.translation
        record["moved_m"] = round(float(np.linalg.norm(moved)), 4)
        self.record = record


def _set_pose(actor: Any, change: Pose) -> None:
    """Apply the world transform `change` to an actor, or to the articulation a link is part of."""
    import sapien

    articulation = getattr(actor, "articulation", None)
    if articulation is not None:  # a jointed object moves with what it is jointed to
        target = articulation
        current = Pose.from_pos_quat(*_raw(articulation.pose.raw_pose), "wxyz")
        new = change @ current
        target.set_root_pose(sapien.Pose(p=new.translation, q=matrix_to_quat(new.rotation, "wxyz")))
        return
    current = Pose.from_pos_quat(*_raw(actor.pose.raw_pose), "wxyz")
    new = change @ current
    actor.set_pose(sapien.Pose(p=new.translation, q=matrix_to_quat(new.rotation, "wxyz")))
    if hasattr(actor, "set_linear_velocity"):
        actor.set_linear_velocity(np.zeros(3))
        actor.set_angular_velocity(np.zeros(3))


def _raw(raw_pose: Any) -> tuple[np.ndarray, np.ndarray]:
    raw = raw_pose[0].cpu().numpy().astype(float) if hasattr(raw_pose, "cpu") else np.asarray(raw_pose, float)
    return raw[:3], raw[3:]
