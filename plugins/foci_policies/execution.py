"""Turning TCP waypoints into robot motion, shared by every policy.

Plan a collision-free path to the first waypoint, track the rest (Cartesian), execute both in the
simulator, then fire the subtask's gripper event. Planning failures come back typed and are
never raised: a policy reports them as the episode's failure.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from foci_core.errors import PluginError
from foci_core.geometry.se3 import Pose
from foci_core.parts.interfaces import Embodiment, MotionPlanner, Simulator
from foci_core.parts.privileged import PLANNING_SCENE, privileged
from foci_core.running import stopwatch
from foci_core.types import (
    CollisionObject,
    EpisodeFailure,
    JointTrajectory,
    Observation,
    PlanFailure,
    PlanningScene,
    PlanResult,
    SubtaskSpec,
)

from .compliance import CompliantTracker
from .config import ExecutionSettings
from .fixtures import within_an_object
from .outcomes import AirApproach, Correction, StepOutcome

# a segment that starts with the held object inside its target is entered from up to this far
# back along its first stretch (m), where the object is this far clear of the target's hull
ENTRY_BACKOFF = 0.2
ENTRY_CLEARANCE = 0.01
# before a held object is taken into contact the arm comes to rest this near its waypoint (m),
# in at most this many rounds of this many control steps
REST_TOLERANCE = 0.0005
REST_ROUNDS = 4
REST_STEPS = 5


class Executor:
    """Plans and executes TCP waypoint sequences for one simulator, planner and gripper."""

    def __init__(
        self, simulator: Simulator, planner: MotionPlanner, embodiment: Embodiment, settings: ExecutionSettings
    ):
        self.sim = simulator
        self.planner = planner
        self.embodiment = embodiment
        self.settings = settings
        self._ready_for: tuple | None = None
        self._fixtures: list[CollisionObject] | None = None  # this episode's non-task obstacles
        self.sag: np.ndarray | None = None  # joint targets' raise that holds the current load (come_to_rest)
        # closed loop: called every `feedback.every_steps` while a segment is tracked; returns what
        # moved (a `Correction`) or None (set by the policy per segment, None for open loop)
        self.monitor: Callable[[], Correction | None] | None = None
        self.replanned: list[tuple[JointTrajectory, PlanningScene]] = []  # the episode's re-planned tracks

    def prepare(self) -> None:
        """(Re)load the robot model into the planner when the simulator's robot changed."""
        robot = self.sim.robot_description()
        base = self.sim.robot_base_pose()
        name = getattr(robot, "name", None)
        wanted = getattr(self.embodiment, "robot", None)
        if wanted is not None and name is not None and name != wanted:
            raise PluginError(
                f"embodiment '{type(self.embodiment).__name__}' is a gripper of the {wanted}, "
                f"but the simulator runs the {name}: set embodiment.type={name} "
                f"(or simulator.robot={wanted})"
            )
        # the base moves with a table-height perturbation, so it is part of what was set up
        key = (repr(robot), tuple(np.round(base.matrix, 6).ravel()))
        if key != self._ready_for:
            self.planner.setup(robot, self.sim.dt, base_pose=base)
            self.planner.set_embodiment(self.embodiment)
            self._ready_for = key

    def canonical_tcp(self) -> Pose:
        """The TCP pose now, in the canonical frame skills are learned in."""
        return self.embodiment.from_robot(self.sim.tcp_pose())

    @stopwatch.timed("perception")
    def observe_scene(self, observation: Observation, task_objects: tuple[str, ...]) -> int:
        """Fix this episode's obstacles other than the task objects: read off the observation's
        scene cloud (`planning_scene: observed`, the default) or, as an upper-bound ablation,
        the simulator's true fixtures (`privileged`). Returns how many there are."""
        if self.settings.planning_scene == "privileged":
            with privileged(PLANNING_SCENE):
                self._fixtures = [o for o in self.sim.collision_objects() if o.name not in task_objects]
        else:
            from foci_core.perception.obstacles import observed_obstacles

            self._fixtures = observed_obstacles(
                observation.scene_cloud, self.sim.robot_base_pose(), self.settings.observed_scene
            )
        return len(self._fixtures)

    @property
    def table(self) -> str | None:
        """The name of the table among this episode's obstacles (None if there is none)."""
        from foci_core.perception.obstacles import TABLE

        names = [o.name for o in self._fixtures or []]
        return TABLE if TABLE in names else next((n for n in names if "table" in n), None)

    def scene(
        self,
        object_poses: dict[str, Pose],
        meshes: dict[str, object],
        held: str | None,
        allowed: set[tuple[str, str]],
        articulated: frozenset[str] = frozenset(),
    ) -> PlanningScene:
        """The task objects at the policy's estimated poses with their meshes, the held one
        attached to the hand at its grasp offset, and the episode's other obstacles
        (`observe_scene`) but those standing within an `articulated` object's box."""
        if self._fixtures is None:
            raise RuntimeError("Executor.observe_scene must run at the start of each episode")
        obstacles = [
            CollisionObject(name, pose, meshes.get(name))
            for name, pose in object_poses.items()
            if meshes.get(name) is not None
        ]
        boxes = [o for o in obstacles if o.name in articulated]
        obstacles.extend(f for f in self._fixtures if not within_an_object(f, boxes))
        attached = None
        if held is not None:
            tcp = self.sim.tcp_pose()
            attached = CollisionObject(held, tcp.inv() @ object_poses[held], meshes.get(held))
        # closed, the fingers are checked where the encoders put them (on a thin bar, far inside
        # an open hand's); open, as the robot model holds them
        opening = self.sim.gripper_width() if self.sim.gripper_closed() else None
        return PlanningScene(
            obstacles=obstacles, attached=attached, allowed_contacts=set(allowed), finger_opening=opening
        )

    def move(
        self,
        canonical_tcp: Pose,
        scene: PlanningScene,
        closed: bool,
        approach_scene: PlanningScene | None = None,
        correct: Callable[[Pose], Pose] | None = None,
        compliant: bool = False,
        target: str | None = None,
        check_whole: bool = False,
        carried: bool = True,
    ) -> StepOutcome:
        """Plan to canonical_tcp[0] (collision-free in `approach_scene`, default `scene`), track
        canonical_tcp[1:] (checked in `scene`), execute. `correct`, called once the first
        waypoint is reached, may return the rest anew (a held object seen again). `compliant`:
        the end of the tracked part is the compliant final approach where the settings ask for
        it (`tracking: compliant`). `target`: the object the segment acts on; a segment that
        starts with the held object inside it is entered from outside (`way_in`). `check_whole`:
        plan the tracked part too before the arm moves, and fail without moving if it cannot be
        followed (so that another candidate can be tried). Not for a compliant end, which is
        meant to meet contact that the plan would call a collision. `carried`: a held object
        that can be lifted (not a drawer or a lever: `TaskSpec.jointed`) comes from above
        (`approach_from_above`); a held jointed one goes straight to the first waypoint, and
        only where that line cannot be followed along a planned path."""
        self.sag = None
        if target is not None and carried:  # a jointed object sits in what it is jointed to
            canonical_tcp = self.way_in(canonical_tcp, scene, target)
        robot_tcp = self.embodiment.to_robot(canonical_tcp)
        if len(robot_tcp.shape) == 0:
            robot_tcp = Pose(robot_tcp.matrix[None])
        seconds = 0.0
        compliance = None
        if compliant and self.settings.tracking == "compliant":
            compliance = CompliantTracker(self, self.settings.compliance)
            tare = compliance.tare()
        approach, descent, arrive, planned = (
            AirApproach.none() if not carried else self._from_above(robot_tcp[0], approach_scene or scene, closed)
        )
        seconds += planned
        if not carried and closed:
            # a held drawer or lever moves only along its joint, so the hand goes to the first
            # waypoint in a straight line from where it is (a free path through joint space
            # would drag it about); checked in `scene`, as it touches what it is jointed to
            along = self.planner.track(self.sim.qpos(), robot_tcp[:1], scene, gripper_closed=closed)
            seconds += along.planning_time
            if along.success:
                approach, arrive = [along.trajectory], along.trajectory.positions[-1]
        if descent is None and not approach:  # a planned path to the first waypoint
            first: PlanResult = self.planner.plan_to_pose(
                self.sim.qpos(), robot_tcp[0], approach_scene or scene, gripper_closed=closed
            )
            seconds += first.planning_time
            if not first.success and approach_scene is not None and first.failure == PlanFailure.GOAL_IN_COLLISION:
                # the first waypoint itself touches the target (a segment that starts in contact)
                first = self.planner.plan_to_pose(self.sim.qpos(), robot_tcp[0], scene, gripper_closed=closed)
                seconds += first.planning_time
            if not first.success:
                return StepOutcome(False, EpisodeFailure.PLANNING, _reason("approach", first), seconds)
            approach, arrive = [first.trajectory], first.trajectory.positions[-1]
        if check_whole and len(robot_tcp) > 1 and compliance is None:
            whole = self.planner.track(arrive, robot_tcp[1:], scene, gripper_closed=closed)
            seconds += whole.planning_time
            if not whole.success:
                return StepOutcome(False, EpisodeFailure.PLANNING, _reason("tracking", whole), seconds)
        for step, trajectory in enumerate(approach):
            self.sim.execute(trajectory)
            if step == 0 and descent is not None and len(approach) > 1 and self.monitor is not None:
                # closed loop: the held object just lifted clear of the table, in the air and in
                # view (a slip in the fingers shows here, not yet hidden in the target)
                correction = self.monitor()
                if correction is not None:
                    canonical_tcp = correction.apply(canonical_tcp)
                    robot_tcp = Pose(self.embodiment.to_robot(canonical_tcp).matrix.reshape(-1, 4, 4))
                    scene = correction.scene or scene
                    again = self._over_and_down(robot_tcp[0], approach_scene or scene, closed)
                    seconds += again.seconds
                    if again.descent is None:
                        return StepOutcome(False, EpisodeFailure.PLANNING, "re-planned approach failed", seconds)
                    for rest in again.before:
                        self.sim.execute(rest)
                    descent, arrive = again.descent, again.arrive
                    break
        if descent is not None:
            down = self.track_robot_tcp(descent, approach_scene or scene, closed)
            seconds += down.plan_seconds
            if not down.ok:
                down.plan_seconds = seconds
                return down
        if len(robot_tcp) == 1:
            return StepOutcome(True, plan_seconds=seconds, moved=True)
        if compliant and self.settings.rest_before_contact:
            self.come_to_rest(robot_tcp[0], arrive)
        remaining = robot_tcp[1:]
        if correct is not None:
            remaining = self.embodiment.to_robot(correct(canonical_tcp[1:]))
            remaining = Pose(remaining.matrix.reshape(-1, 4, 4))
        if compliance is not None:
            rest = compliance.follow(remaining, scene, closed, tare)
        else:
            rest = self.track_robot_tcp(remaining, scene, closed)
        rest.plan_seconds += seconds
        return rest

    def _from_above(self, robot_tcp: Pose, scene: PlanningScene, closed: bool) -> AirApproach:
        """A held object's free move to a segment's first waypoint `robot_tcp` by way of the air:
        a straight rise of `approach_from_above` m where the arm is (where it can be followed),
        the planned path to that height above the waypoint, and a straight descent onto it.
        The first waypoint is often just above the target (a hook hovering over the cube it is
        to pull), and a grasped object often starts beside it on the table; a free path between
        the two skims past the target with the planner's few millimetres, which a loaded arm
        lagging below its plan does not keep. No descent (`AirApproach.none`) where the settings
        turn it off, nothing is held, the move is shorter than twice the rise (the hand already
        there, as after grasping a handle), or the way from above cannot be planned: then the
        path goes straight to the waypoint."""
        height = self.settings.approach_from_above
        if height <= 0 or scene.attached is None:
            return AirApproach.none()
        tcp = self.sim.tcp_pose()
        if np.linalg.norm(tcp.translation - robot_tcp.translation) < 2 * height:
            return AirApproach.none()
        up = Pose.from_rt(None, np.array([0.0, 0.0, height]))
        start, before, seconds = self.sim.qpos(), [], 0.0
        rise = self.planner.track(start, Pose((up @ tcp).matrix[None]), scene, gripper_closed=closed)
        seconds += rise.planning_time
        if rise.success:
            start, before = rise.trajectory.positions[-1], [rise.trajectory]
        over = self._over_and_down(robot_tcp, scene, closed, start)
        if over.descent is None:
            return AirApproach.none(seconds + over.seconds)
        return AirApproach(before + over.before, over.descent, over.arrive, seconds + over.seconds)

    def _over_and_down(
        self, robot_tcp: Pose, scene: PlanningScene, closed: bool, start: np.ndarray | None = None
    ) -> AirApproach:
        """The planned path from `start` (default: the arm now) to `approach_from_above` over
        the waypoint `robot_tcp`, and the straight descent onto it (see `_from_above`)."""
        up = Pose.from_rt(None, np.array([0.0, 0.0, self.settings.approach_from_above]))
        start = self.sim.qpos() if start is None else start
        first = self.planner.plan_to_pose(start, up @ robot_tcp, scene, gripper_closed=closed)
        seconds = first.planning_time
        if not first.success:
            return AirApproach.none(seconds)
        descent = Pose(robot_tcp.matrix[None])
        down = self.planner.track(first.trajectory.positions[-1], descent, scene, gripper_closed=closed)
        seconds += down.planning_time
        if not down.success:
            return AirApproach.none(seconds)
        return AirApproach([first.trajectory], descent, down.trajectory.positions[-1], seconds)

    def way_in(self, canonical_tcp: Pose, scene: PlanningScene, target: str) -> Pose:
        """`canonical_tcp` with a waypoint put in front where its first one has the held object
        already inside `target`'s hull: a segment cut once the contact had begun (a peg part way
        into its hole). The new waypoint lies on the segment's first stretch carried on
        backwards, the first waypoint's orientation, nearest first where the held object is
        `ENTRY_CLEARANCE` clear of the hull, out to `ENTRY_BACKOFF`. A free path straight to a
        pose inside a hole would come at it from any side; from there the arm follows the
        segment in. Unchanged when the settings turn it off (`way_in: false`), nothing is held,
        the target is not in the scene, the segment has no first stretch, or no such pose is
        within reach."""
        mats = canonical_tcp.matrix.reshape(-1, 4, 4)
        held = scene.attached
        hull = next((o for o in scene.obstacles if o.name == target and o.mesh is not None), None)
        if not self.settings.way_in or held is None or held.mesh is None or hull is None or len(mats) < 2:
            return canonical_tcp
        from scipy.spatial import ConvexHull

        facets = ConvexHull(hull.pose.apply(np.asarray(hull.mesh.vertices, float))).equations
        in_tcp = held.pose.apply(np.asarray(held.mesh.vertices, float))  # held object, robot TCP frame

        def reach(canonical: np.ndarray) -> float:
            """How far inside the hull the held object's deepest vertex is (< 0: clear by that)."""
            points = self.embodiment.to_robot(Pose(canonical)).apply(in_tcp)
            return float((points @ facets[:, :3].T + facets[:, 3]).max(axis=1).min() * -1.0)

        if reach(mats[0]) < -ENTRY_CLEARANCE:
            return canonical_tcp
        first, rest = mats[0, :3, 3], mats[1:, :3, 3]
        moving = np.linalg.norm(rest - first, axis=1) > 0.002
        if not moving.any():
            return canonical_tcp
        back = first - rest[np.argmax(moving)]
        back /= np.linalg.norm(back)
        for distance in np.arange(0.005, ENTRY_BACKOFF + 1e-9, 0.005):
            entry = mats[0].copy()
            entry[:3, 3] = first + distance * back
            if reach(entry) < -ENTRY_CLEARANCE:
                return Pose(np.concatenate([entry[None], mats]))
        return canonical_tcp

    def track(self, canonical_tcp: Pose, scene: PlanningScene, closed: bool, partial: bool = False) -> StepOutcome:
        """Follow the TCP waypoints from where the arm is (Cartesian, no free-space plan).
        `partial`: where the whole cannot be followed, follow the waypoints up to the failure
        that the planner reports (`PlanResult.followed`), and say how many (`followed`)."""
        robot_tcp = self.embodiment.to_robot(canonical_tcp)
        return self.track_robot_tcp(Pose(robot_tcp.matrix.reshape(-1, 4, 4)), scene, closed, partial)

    def track_robot_tcp(
        self, robot_tcp: Pose, scene: PlanningScene, closed: bool, partial: bool = False
    ) -> StepOutcome:
        """Follow TCP waypoints given in the robot's own TCP frame (see `track`)."""
        rest = self.planner.track(self.sim.qpos(), robot_tcp, scene, gripper_closed=closed)
        seconds, followed = rest.planning_time, None
        if not rest.success and partial and rest.followed > 0:
            cut = self.planner.track(self.sim.qpos(), robot_tcp[: rest.followed], scene, gripper_closed=closed)
            seconds += cut.planning_time
            if cut.success:
                rest, followed = cut, rest.followed
        if not rest.success:
            return StepOutcome(False, EpisodeFailure.PLANNING, _reason("tracking", rest), seconds, moved=True)
        every = self.settings.feedback.every_steps if self.settings.closed_loop else 0
        if self.monitor is None or every <= 0:
            self.execute_held(rest.trajectory)
            return StepOutcome(True, plan_seconds=seconds, moved=True, followed=followed)
        return self._track_watched(
            robot_tcp if followed is None else robot_tcp[:followed],
            rest.trajectory,
            scene,
            closed,
            seconds,
            followed,
            every,
        )

    def _track_watched(
        self,
        robot_tcp: Pose,
        trajectory: JointTrajectory,
        scene: PlanningScene,
        closed: bool,
        seconds: float,
        followed: int | None,
        every: int,
    ) -> StepOutcome:
        """Execute a tracked segment `every` control steps at a time, asking `monitor` in between
        whether the world moved; where it did, the waypoints not yet passed are carried into the
        moved frames (`Correction`) and tracked again from where the arm is, at most
        `feedback.replans` times."""
        replans = 0
        while True:
            positions = np.asarray(trajectory.positions, float)
            grip = np.asarray(trajectory.gripper_closed, bool)
            correction, done = None, 0
            while done < len(positions):
                chunk = slice(done, done + every)
                self.execute_held(JointTrajectory(positions[chunk], grip[chunk], trajectory.dt))
                done += every
                if done < len(positions) and replans < self.settings.feedback.replans:
                    correction = self.monitor()
                    if correction is not None:
                        break
            if correction is None:
                return StepOutcome(True, plan_seconds=seconds, moved=True, followed=followed)
            remaining = _not_yet_passed(robot_tcp, self.sim.tcp_pose())
            robot_tcp = self.embodiment.to_robot(correction.apply(self.embodiment.from_robot(remaining)))
            robot_tcp = Pose(robot_tcp.matrix.reshape(-1, 4, 4))
            scene = correction.scene or scene
            again = self.planner.track(self.sim.qpos(), robot_tcp, scene, gripper_closed=closed)
            seconds += again.planning_time
            replans += 1
            if not again.success:
                return StepOutcome(
                    False, EpisodeFailure.PLANNING, _reason("re-planned tracking", again), seconds, moved=True
                )
            trajectory, followed = again.trajectory, None
            self.replanned.append((trajectory, scene))

    def gripper_event(self, subtask: SubtaskSpec) -> None:
        self.sag = None  # the load changes
        if subtask.gripper_event == "close":
            self.sim.set_gripper(True)
        elif subtask.gripper_event == "open":
            self.sim.set_gripper(False)

    def retreat(self, scene: PlanningScene) -> None:
        """Lift straight up after a release so the hand does not rest on what it placed."""
        if self.settings.retreat_height <= 0:
            return
        tcp = self.sim.tcp_pose()
        up = Pose.from_rt(None, np.array([0.0, 0.0, self.settings.retreat_height])) @ tcp
        result = self.planner.track(self.sim.qpos(), Pose(up.matrix[None]), scene, gripper_closed=False)
        if result.success:
            self.sim.execute(result.trajectory)

    def come_to_rest(self, robot_tcp: Pose, q: np.ndarray) -> None:
        """Hold the arm at joint target `q` until the TCP (as its joint encoders put it) is within
        `REST_TOLERANCE` of `robot_tcp`, at most `REST_ROUNDS` rounds, raising the target by
        what the joints still fall short each round. A joint-position controller holding a
        load ends a few millimetres low (2-3 mm with a peg, about a hole's clearance); what
        it took to cancel that is kept in `sag` and added to the rest of the segment's
        targets (`execute_held`), since the load stays the same along it."""
        q = np.asarray(q, float)
        closed = self.sim.gripper_closed()
        offset = np.zeros_like(q)
        for _ in range(REST_ROUNDS):
            self.sim.execute(
                JointTrajectory(np.repeat((q + offset)[None], REST_STEPS, 0), np.full(REST_STEPS, closed), self.sim.dt)
            )
            if np.linalg.norm(self.sim.tcp_pose().translation - robot_tcp.translation) <= REST_TOLERANCE:
                break
            offset += q - self.sim.qpos()[: len(q)]
        self.sag = offset

    def execute_held(self, trajectory: JointTrajectory) -> None:
        """Execute `trajectory` with the targets raised by the sag found at rest (if any)."""
        if self.sag is not None and np.any(self.sag):
            trajectory = JointTrajectory(
                np.asarray(trajectory.positions, float) + self.sag, trajectory.gripper_closed, trajectory.dt
            )
        self.sim.execute(trajectory)

    def settle(self) -> None:
        if self.settings.settle_steps > 0:
            self.sim.set_gripper(self.sim.gripper_closed(), steps=self.settings.settle_steps)


def _not_yet_passed(robot_tcp: Pose, now: Pose) -> Pose:
    """The waypoints after the one nearest the TCP now (the last one at least)."""
    mats = robot_tcp.matrix.reshape(-1, 4, 4)
    nearest = int(np.argmin(np.linalg.norm(mats[:, :3, 3] - now.translation, axis=1)))
    return Pose(mats[min(nearest + 1, len(mats) - 1) :])


def _reason(stage: str, result: PlanResult) -> str:
    failure = result.failure.value if isinstance(result.failure, PlanFailure) else str(result.failure)
    return f"{stage}: {failure}" + (f" ({result.message})" if result.message else "")


def move_first_that_plans(executor: Executor, candidates: list[Pose], **move) -> tuple[StepOutcome, int]:
    """Try `executor.move(candidate, **move)` in turn until one can be planned whole; the last
    candidate is moved as far as it goes. Returns the outcome and the index of the one moved.
    Candidates are what a policy holds equally good: its goal head's modes, or a grasp turned by
    the object's symmetry."""
    outcome, index, seconds = None, 0, 0.0
    for index, candidate in enumerate(candidates):
        last = index == len(candidates) - 1
        outcome = executor.move(candidate, check_whole=not last, **move)
        seconds += outcome.plan_seconds
        if outcome.ok or outcome.moved or last:
            break
    outcome.plan_seconds = seconds  # every try's planning
    return outcome, index
