"""The compliant final approach: the end of an object-object segment in small steps, each
checked against the wrist force (`execution.tracking: compliant`).

Position tracking drives the held object to the predicted pose whatever it meets, so a peg a few
millimetres off its hole is shoved along the box face or out of the fingers. Here the last
`final_distance` of the path is cut into `step`-long moves; after each the wrist force, less its
reading before the stretch (the held object's weight), is compared with `force_limit`. A move
that meets more is taken back, and offsets across the approach direction are tried on a spiral
(the search a person does with a plug); when none lets the tip advance, the arm stops where it
was, short of the goal, without pressing on. A step the planning scene says would touch
something (the wrist meeting the box face) stops the arm the same way. Only the robot's own
sensing and its planning scene are read.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from foci_core.errors import PluginError
from foci_core.geometry.se3 import Pose
from foci_core.types import PlanningScene

from .config import ComplianceSettings
from .outcomes import StepOutcome

if TYPE_CHECKING:  # the executor hands itself in: a type here, never an import at run time
    from .execution import Executor

GOLDEN_ANGLE = np.pi * (3.0 - np.sqrt(5.0))


def search_offsets(direction: np.ndarray, radius: float, count: int) -> np.ndarray:
    """(count, 3) offsets across `direction`, on a spiral from near the axis out to `radius`."""
    if count <= 0 or radius <= 0:
        return np.zeros((0, 3))
    d = np.asarray(direction, float) / max(np.linalg.norm(direction), 1e-12)
    helper = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(d, helper)
    u /= np.linalg.norm(u)
    v = np.cross(d, u)
    k = np.arange(1, count + 1)
    r = radius * np.sqrt(k / count)
    a = k * GOLDEN_ANGLE
    return r[:, None] * (np.cos(a)[:, None] * u + np.sin(a)[:, None] * v)


def densify(waypoints: Pose, start: Pose, step: float) -> Pose:
    """The path start -> waypoints[0] -> ... cut so that no piece moves the TCP more than `step`
    (start itself left out)."""
    out = []
    previous = start
    for pose in waypoints:
        gap = float(np.linalg.norm(pose.translation - previous.translation))
        pieces = max(1, int(np.ceil(gap / step)))
        for t in np.arange(1, pieces + 1) / pieces:
            out.append(previous.interpolate(pose, float(t)).matrix)
        previous = pose
    return Pose(np.stack(out))


def split_final(waypoints: Pose, start: Pose, distance: float) -> tuple[Pose | None, Pose]:
    """(the waypoints before the final stretch or None, the final stretch's waypoints): the last
    `distance` of TCP travel along start -> waypoints is the final stretch."""
    points = np.concatenate([start.translation[None], waypoints.translation])
    legs = np.linalg.norm(np.diff(points, axis=0), axis=1)  # legs[k]: points[k] -> waypoints[k]
    left = np.append(np.cumsum(legs[::-1])[::-1], 0.0)  # left[k]: travel from points[k] to the end
    if left[0] <= distance:
        return None, waypoints
    k = int(np.nonzero(left > distance)[0][-1])  # the leg the stretch begins on
    begin = start if k == 0 else waypoints[k - 1]
    cut = begin.interpolate(waypoints[k], float((left[k] - distance) / legs[k]))
    head = Pose(np.concatenate([waypoints.matrix[:k], cut.matrix[None]]))
    return head, waypoints[k:]


class CompliantTracker:
    """Follows TCP waypoints (robot frame) from where the arm is, step by step, for one executor."""

    def __init__(self, executor: Executor, settings: ComplianceSettings):
        self.executor = executor
        self.settings = settings

    def _force(self) -> np.ndarray:
        force = self.executor.sim.wrist_force()
        if force is None:
            raise PluginError(
                f"simulator {type(self.executor.sim).__name__} senses no wrist force: "
                "execution.tracking=compliant needs it (use position)"
            )
        return np.asarray(force, float)

    def _step_to(self, target: Pose, scene: PlanningScene, closed: bool) -> tuple[bool, float, str]:
        """Move to `target`; (whether the tracker found a path, seconds planning, why not)."""
        planner, sim = self.executor.planner, self.executor.sim
        result = planner.track(sim.qpos(), Pose(target.matrix[None]), scene, gripper_closed=closed)
        if result.success:
            self.executor.execute_held(result.trajectory)
        failure = getattr(result.failure, "value", str(result.failure))
        return result.success, result.planning_time, "" if result.success else f"{failure}: {result.message}"

    def _load(self, tare: np.ndarray) -> float:
        """The size of the force now, against the tare (N)."""
        return float(np.linalg.norm(self._force() - tare))

    def _ease_off(
        self, at: Pose, direction: np.ndarray, tare: np.ndarray, scene: PlanningScene, closed: bool, tries: int = 5
    ) -> tuple[Pose, float]:
        """Back away from `at` against `direction`, a step at a time, until the force is under
        the limit again (a pressed contact keeps some of its load when the arm returns to where
        it first met it); (the pose it rests at, seconds planning)."""
        seconds = 0.0
        d = direction / max(np.linalg.norm(direction), 1e-12)
        for _ in range(tries):
            if self._load(tare) <= self.settings.force_limit:
                break
            back = Pose.from_rt(None, -self.settings.step * d) @ at
            ok, dt, _ = self._step_to(back, scene, closed)
            seconds += dt
            if not ok:
                break
            at = back
        return at, seconds

    def tare(self) -> np.ndarray:
        """The force reading to take later readings against: read at rest before the segment's
        free approach, with nothing touched but what is held (its weight; at most that where it
        still rests on the table). At the segment's first waypoint the held object may already
        press on its target."""
        return self._force()

    def follow(self, waypoints: Pose, scene: PlanningScene, closed: bool, tare: np.ndarray) -> StepOutcome:
        s = self.settings
        start = self.executor.sim.tcp_pose()
        head, final = split_final(waypoints, start, s.final_distance)
        seconds = 0.0
        if head is not None:
            outcome = self.executor.track_robot_tcp(head, scene, closed)
            if not outcome.ok:
                return outcome
            seconds += outcome.plan_seconds
        path = densify(final, self.executor.sim.tcp_pose(), s.step)
        shift = np.zeros(3)  # the offset a search found, kept for the rest of the path
        previous = self.executor.sim.tcp_pose()
        record: dict[str, Any] = {"steps": len(path), "searches": 0, "peak_force": 0.0}
        for i in range(len(path)):
            target = Pose.from_rt(None, shift) @ path[i]
            ok, dt, why = self._step_to(target, scene, closed)
            seconds += dt
            if not ok:
                # the planning scene says the next step would touch (or cannot reach): stop
                # short here, as at the force limit, rather than abandon the segment
                record["blocked"] = why[:160]
                return _stopped(record, i, path, shift, previous, seconds, f"the next step blocked ({why[:80]})")
            force = self._load(tare)
            record["peak_force"] = round(max(record["peak_force"], force), 2)
            if force <= s.force_limit:
                previous = target
                continue
            # jammed: back to the last free pose, then try the way in a little to the side
            record["searches"] += 1
            seconds += self._step_to(previous, scene, closed)[1]
            direction = target.translation - previous.translation
            found = False
            for offset in search_offsets(direction, s.search_radius, s.search_points):
                aside = Pose.from_rt(None, offset) @ previous
                seconds += self._step_to(aside, scene, closed)[1]
                ahead = Pose.from_rt(None, offset) @ target
                ok, dt, _ = self._step_to(ahead, scene, closed)
                seconds += dt
                force = self._load(tare)
                record["peak_force"] = round(max(record["peak_force"], force), 2)
                if ok and force <= s.force_limit:
                    shift, previous, found = shift + offset, ahead, True
                    break
                seconds += self._step_to(aside, scene, closed)[1]
            if not found:
                seconds += self._step_to(previous, scene, closed)[1]
                previous, dt = self._ease_off(previous, direction, tare, scene, closed)
                seconds += dt
                return _stopped(record, i, path, shift, previous, seconds, "at the force limit")
        return StepOutcome(True, plan_seconds=seconds, moved=True, details=record)


def _stopped(
    record: dict[str, Any], step: int, path: Pose, shift: np.ndarray, at: Pose, seconds: float, why: str
) -> StepOutcome:
    """The outcome of a stretch that ends short of its goal, at `at` (the arm stays there)."""
    left = float(np.linalg.norm(path.translation[-1] + shift - at.translation))
    record.update(stopped_at_step=step + 1, left_m=round(left, 4))
    return StepOutcome(
        True, None, f"compliant: stopped {100 * left:.1f} cm short, {why}", seconds, moved=True, details=record
    )
