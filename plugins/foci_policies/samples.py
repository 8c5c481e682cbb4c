"""Training samples (P_src, P_tgt, instruction, tau_rel) from demos: segments, poses, clouds.

For every subtask segment of every demo, tau_rel is T_tgt^-1 T_src sampled at n waypoints over
[t_start, t_goal] (from the demo's recorded poses). Each observation the demo holds from before
the segment starts gives one sample: the objects' clouds in their own estimated frames. Several
observation times per demo give several samples with the same target trajectory (the paper's
data multiplication). A gripper-object interaction's source is the gripper, whose canonical cloud
is the gripper model's, the same in every sample.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from foci_core.errors import FociError
from foci_core.geometry.gripper import canonical_gripper_cloud as gripper_cloud
from foci_core.geometry.relative_motion import relative_track, relative_waypoints
from foci_core.geometry.se3 import Pose, rotation_angle
from foci_core.geometry.symmetry import equivalent_nearest, get_symmetry, nearest_to_seen
from foci_core.parts.interfaces import PoseEstimator, Segmenter
from foci_core.running import stopwatch
from foci_core.types import (
    GRIPPER,
    Demo,
    InteractionKind,
    InteractionSegment,
    Mesh,
    Observation,
    TaskSpec,
    TrainingSample,
)

# Aligning frames across demos: a turn that moves the goal 1 cm counts as much as one of 0.2 rad.
ALIGN_METRES_PER_RADIAN = 0.05
MeshLookup = Callable[[str], "Mesh | None"]


def canonical_cloud(
    points: np.ndarray, pose: Pose, voxel_size: float, count: int, method: str, rng: np.random.Generator
) -> np.ndarray:
    from foci_core.perception.canonical import canonicalize

    return canonicalize(points, pose, voxel_size=voxel_size, num_points=count, sampling=method, rng=rng)


def symmetric_representative(pose: Pose, symmetry: str | None) -> Pose:
    """One frame for a symmetric object: of the poses that look the same, the one whose
    rotation is nearest the world's axes. Ground truth and an estimate that differ by a symmetry
    then give the same frame, so what was learned in one transfers to the other."""
    if not symmetry or symmetry == "none":
        return pose
    from foci_core.geometry.symmetry import fold_pose

    return fold_pose(pose, Pose(), symmetry)


@dataclasses.dataclass(eq=False)
class SampleBuilder:
    """Builds samples for one task with the recipe's segmenter and pose estimator. `gripper`:
    the GOI source cloud (the embodiment's canonical gripper; default: the canonical gripper with
    `gripper_points` points)."""

    segmenter: Segmenter
    estimator: PoseEstimator
    meshes: MeshLookup
    horizon: int
    num_points: int
    voxel_size: float
    sampling: str
    gripper_points: dataclasses.InitVar[int]
    seed: dataclasses.InitVar[int] = 0
    symmetries: dict[str, str] = dataclasses.field(default_factory=dict)
    gripper: np.ndarray | None = None
    seen: dict[str, list[np.ndarray]] = dataclasses.field(default_factory=dict)  # object -> demos' start rotations
    rng: np.random.Generator = dataclasses.field(init=False)

    def __post_init__(self, gripper_points: int, seed: int) -> None:
        self.symmetries = dict(self.symmetries or {})
        if self.gripper is None:
            self.gripper = gripper_cloud(gripper_points)
        self.rng = np.random.default_rng(seed)

    @stopwatch.timed("perception")
    def object_cloud(
        self, observation: Observation, name: str, mesh: Mesh | None = None, axes: np.ndarray | None = None
    ) -> tuple[np.ndarray, Pose] | None:
        """(canonical cloud, estimated pose) of `name`, or None when the camera did not see it.
        `mesh` is the object's model when the caller has it (a demo's own), else the lookup's;
        `axes` (3x3) replace the estimate's rotation (a relation learned in another frame's axes)."""
        points = observation.clouds.get(name)
        if points is None or len(points) < 10:
            return None
        estimate = self.estimator.estimate(observation, name, mesh if mesh is not None else self.meshes(name))
        if estimate.confidence <= 0:
            return None
        pose = estimate.pose
        if estimate.info.get("ties"):  # poses its colours no longer tell apart: the one the demos showed
            pose = nearest_to_seen([pose, *(Pose(np.asarray(t)) for t in estimate.info["ties"])], self.seen.get(name))
        pose = symmetric_representative(pose, self.symmetries.get(name))
        if axes is not None:
            pose = Pose.from_rt(axes, pose.translation)
        cloud = canonical_cloud(points, pose, self.voxel_size, self.num_points, self.sampling, self.rng)
        return cloud, pose

    def cloud_in(self, observation: Observation, name: str, pose: Pose) -> np.ndarray:
        """`name`'s points in `observation` as a canonical cloud in the frame `pose`."""
        return canonical_cloud(
            observation.clouds[name], pose, self.voxel_size, self.num_points, self.sampling, self.rng
        )

    def for_demo(
        self,
        demo: Demo,
        task: TaskSpec,
        references: dict[int, Pose] | None = None,
        segments: list[InteractionSegment] | None = None,
    ) -> list[TrainingSample]:
        """The demo's samples, one subtask's from each of `segments` (default: the segmenter's).
        `references` (subtask index -> the goal relation of the first demo's first sample,
        filled in where missing) align a symmetric target's frame across demos: see
        `aligned_frame`."""
        references = {} if references is None else references
        if len(demo.subtask_ends) != len(task.subtasks):
            raise FociError(
                f"demo {demo.task} seed {demo.seed} has {len(demo.subtask_ends)} subtask ends; "
                f"task '{task.name}' has {len(task.subtasks)} subtasks"
            )
        samples = []
        # The demo's own meshes: objects may differ per seed (PegInsertionSide sizes, scale perturbation).
        own = demo.meshes or {}
        for segment in self.segmenter.segment(demo, task) if segments is None else segments:
            check_motion(demo, task, segment)
            recorded = relative_waypoints(demo, segment, self.horizon)
            made, unseen = len(samples), []
            for step in sorted(demo.observations):
                if step > segment.t_start:
                    continue  # only what the policy could see before the interaction starts
                obs = demo.observations[step]
                axes = relation_axes(task, segment.subtask_index, demo_frame=demo)
                target = self.object_cloud(obs, segment.target, own.get(segment.target), axes)
                if target is None:
                    unseen.append((step, segment.target))
                    continue
                target_cloud, target_pose = target
                if segment.kind == InteractionKind.GOI:
                    source_cloud, source_pose = self.gripper, obs.tcp_pose
                else:
                    source = self.object_cloud(obs, segment.source, own.get(segment.source))
                    if source is None:
                        unseen.append((step, segment.source))
                        continue
                    source_cloud, source_pose = source
                # tau in the frames the clouds are in: the recorded tracks re-expressed in the
                # (symmetry-resolved, estimated) frames fixed at this observation
                rel = self._frame_change(demo, segment.target, step, target_pose).inv() @ recorded
                if segment.kind != InteractionKind.GOI:
                    rel = rel @ self._frame_change(demo, segment.source, step, source_pose)
                reference = references.setdefault(segment.subtask_index, rel[-1])
                source = None if segment.kind == InteractionKind.GOI else segment.source
                turn = None if axes is not None else self.aligned_frame(segment.target, source, rel[-1], reference)
                if turn is not None:  # the same object, in the frame that agrees with the first demo
                    target_pose = target_pose @ turn
                    target_cloud = canonical_cloud(
                        obs.clouds[segment.target],
                        target_pose,
                        self.voxel_size,
                        self.num_points,
                        self.sampling,
                        self.rng,
                    )
                    rel = turn.inv() @ rel
                samples.append(
                    TrainingSample(
                        task=task.name,
                        kind=segment.kind,
                        instruction=segment.instruction,
                        source_cloud=source_cloud,
                        target_cloud=target_cloud,
                        rel_traj=rel,
                        source_in_target=target_pose.inv() @ source_pose,
                        demo_seed=demo.seed,
                        obs_step=step,
                    )
                )
            if len(samples) == made:
                seen = ", ".join(f"'{name}' at step {step}" for step, name in unseen) or "no observation"
                raise FociError(
                    f"{label_of(demo, task, segment)}: no training label: the pose estimator finds "
                    f"the objects in none of the demo's observations up to the segment's start "
                    f"(step {segment.t_start}; unseen: {seen}); record the demo again, or give "
                    "the task a camera that sees them (docs/plugins.md, 'A task')"
                )
        return samples

    def aligned_frame(self, target: str, source: str | None, goal: Pose, reference: Pose) -> Pose | None:
        """The symmetry turn g (target frame -> target frame @ g) that brings this sample's goal
        relation nearest `reference`, the first demo's; None where no turn does better than none.

        A symmetric target looks the same in each of its equivalent frames, and the frame used
        (the one nearest the world's axes) is the same at test time, so what differs between
        demos is which side of the target the demonstrator chose. Left unaligned, five demos of
        stack-pyramid put the red cube on four sides of the green one; the model that places it
        and the model that stacks the blue cube on both then pick their sides apart. Aligned, the
        demos agree on one side, as a single demo does. Finite groups only: a continuous one has
        no preferred side to disagree about. Rotations are compared up to the source's own
        symmetry (`source` None: the gripper)."""
        sym = get_symmetry(self.symmetries.get(target))
        if sym.is_continuous or len(sym.rotations) < 2:
            return None
        source_symmetry = self.symmetries.get(source) if source else None

        def cost(g: np.ndarray) -> float:
            moved = Pose.from_rt(g.T, np.zeros(3)) @ goal
            rotation = equivalent_nearest(moved.rotation, reference.rotation, source_symmetry)
            return float(
                np.linalg.norm(moved.translation - reference.translation)
                + ALIGN_METRES_PER_RADIAN * rotation_angle(reference.rotation.T @ rotation)
            )

        costs = [cost(g) for g in sym.rotations]
        best = int(np.argmin(costs))
        if costs[best] >= cost(np.eye(3)) - 1e-6:
            return None
        return Pose.from_rt(sym.rotations[best], np.zeros(3))

    @staticmethod
    def _frame_change(demo: Demo, name: str, step: int, frame: Pose) -> Pose:
        """G with recorded_pose(step) @ G = frame: the recorded track's frame to the used one."""
        return demo.object_poses[name][step].inv() @ frame

    def for_demos(
        self, demos: list[Demo], task: TaskSpec, segments: list[list[InteractionSegment]] | None = None
    ) -> list[TrainingSample]:
        """Every demo's samples (`segments`: each demo's, in order; default: the segmenter's)."""
        references: dict[int, Pose] = {}
        each = [None] * len(demos) if segments is None else segments
        samples = [s for d, segs in zip(demos, each) for s in self.for_demo(d, task, references, segs)]
        kinds = {s.kind for s in samples}
        missing = [sub for sub in task.subtasks if sub.kind not in kinds]
        if missing:
            raise FociError(
                f"task '{task.name}': no training sample for the {missing[0].kind.value} subtask "
                f"'{missing[0].instruction}' (the demos' observations never show "
                f"'{missing[0].target}' before the interaction)"
            )
        return samples


# A segment whose source moves less than this relative to its target, over the whole segment, teaches
# nothing but to stay put: a label of zero motion.
STILL_METRES, STILL_RADIANS = 1e-3, np.radians(1.0)


def label_of(demo: Demo, task: TaskSpec, segment) -> str:
    return f"demo seed {demo.seed} of task '{task.name}', subtask {segment.subtask_index} ({segment.instruction})"


def check_motion(demo: Demo, task: TaskSpec, segment) -> None:
    """A FociError naming the demo and subtask where the segment does not move its source
    relative to its target (a degenerate label: a segment cut inside the rest before a gripper
    event, or a source tracked still)."""
    track = relative_track(demo, segment.source, segment.target)[segment.t_start : segment.t_goal + 1]
    moved = track[0].inv() @ track
    metres = float(np.max(np.linalg.norm(moved.translation, axis=1)))
    radians = float(np.max(rotation_angle(moved.rotation)))
    if metres < STILL_METRES and radians < STILL_RADIANS:
        raise FociError(
            f"{label_of(demo, task, segment)}: no training label: its segment [{segment.t_start}, "
            f"{segment.t_goal}] moves '{segment.source}' {metres * 1000:.1f} mm and "
            f"{np.degrees(radians):.1f} deg relative to '{segment.target}' (a label of zero motion); "
            f"check the segmenter ('{segment.segmenter}') and the demo's object tracks"
        )


def relation_axes(
    task: TaskSpec, index: int, demo_frame: Demo | None = None, frame: Pose | None = None
) -> np.ndarray | None:
    """The axes subtask `index` relates its source to its target in, where they are not the
    target's own (`SubtaskSpec.contact_frame: goal`): the goal frame's, as seen in the demo
    `demo_frame` or given as `frame`."""
    sub = task.subtasks[index]
    if not sub.moves or sub.contact_frame != "goal":
        return None
    if frame is None:
        from .pushing import demo_goal_frame

        frame = demo_goal_frame(demo_frame, task, sub.goal)
    return frame.rotation


def is_gripper(name: str) -> bool:
    return name == GRIPPER


def perceived_demos(demos: list[Demo], task: TaskSpec, estimator: PoseEstimator) -> list[Demo]:
    """The demos as a robot would know them: each object's track is what `estimator` sees at the
    demo's observations, held still between them and carried rigidly with the gripper while
    grasped (`foci_core.perception.tracking`), in place of the simulator's recorded poses."""
    from foci_core.perception.tracking import demo_tracks

    out = []
    for demo in demos:
        estimator.begin_episode(int(demo.seed))  # the demo's estimates depend on it alone, as its grounding does
        try:
            tracks = demo_tracks(demo, task, estimator, demo.meshes or None)
        except FociError as exc:
            raise FociError(f"demo seed {demo.seed} of task '{task.name}': {exc}") from None
        out.append(
            dataclasses.replace(
                demo, object_poses={n: t.poses for n, t in tracks.items()}, meta={**demo.meta, "labels": "estimated"}
            )
        )
    return out


def training_demos(demos: list[Demo], task: TaskSpec, estimator: PoseEstimator, labels: str) -> list[Demo]:
    """The demos a policy learns from: perceived (`labels: estimated`), or with the simulator's
    recorded object tracks opened for this use (`privileged`, an upper-bound ablation)."""
    if labels == "estimated":
        return perceived_demos(demos, task, estimator)
    from foci_core.parts.privileged import LABELS, privileged

    with privileged(LABELS):
        return [dataclasses.replace(d, object_poses={n: d.object_poses[n] for n in d.object_poses}) for d in demos]
