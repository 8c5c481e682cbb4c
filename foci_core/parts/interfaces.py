"""The protocol of each kind of part. A plugin implements one of these and registers it.

Every part is built as `Factory(config)` where `config` is an instance of the part's config class
(a `foci_core.parts.config.PartConfig` subclass). Parts that hold torch modules keep torch out of
`foci_core`: their protocol here names the methods, and the implementation imports torch itself.
"""

from __future__ import annotations

import abc
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from foci_core.errors import PluginError
from foci_core.geometry.gripper import canonical_gripper_cloud
from foci_core.geometry.se3 import Pose
from foci_core.parts.config import (
    EmbodimentConfig,
    GoalHeadConfig,
    GroundingConfig,
    PartConfig,
    PlannerConfig,
    PointCloudEncoderConfig,
    PolicyConfig,
    PoseEstimatorConfig,
    SegmenterConfig,
    SimulatorConfig,
    TextEncoderConfig,
)
from foci_core.types import (
    CameraFrame,
    CollisionObject,
    Demo,
    EpisodeResult,
    Grounded,
    InteractionSegment,
    JointTrajectory,
    Mesh,
    Observation,
    PlanningScene,
    PlanResult,
    PoseEstimate,
    RobotState,
    TaskSpec,
    TrainingSample,
)


class Part(abc.ABC):
    """Common base: keeps the validated config.

    Methods with a body here are optional capabilities with their defaults: a part overrides
    them when it has the capability, and callers call them without probing (no `hasattr`).
    """

    config_class: type[PartConfig] = PartConfig
    # The recipe's other parts this one works with, by kind ("segmenter", "pose_estimator", ...;
    # "simulator" is the guarded view a policy may see), plus "choices" (the recipe's part
    # choices: kind -> PartChoice, to build a fresh part or record which were used) and
    # "registry". The pipeline hands each to `connect` as the keyword argument of that name.
    uses: ClassVar[tuple[str, ...]] = ()

    def __init__(self, config: PartConfig | None = None):
        self.config = config if config is not None else self.config_class()

    def connect(self, **parts: Any) -> None:
        """Receive the parts named in `uses`, as keyword arguments of those names, once, right
        after the pipeline built this part. Most parts use none; the default takes none."""
        if parts:
            raise PluginError(
                f"{type(self).__name__} declares `uses` but not `connect` to take {', '.join(sorted(parts))}"
            )

    def begin_episode(self, seed: int) -> None:
        """Called before every evaluation episode with its seed. A part that keeps random state
        between calls (a planner's generator, a noise stream) restarts it here from its own seed
        and this one, so that an episode's outcome depends on its seed alone, never on which
        episodes ran before it in the same process (what lets a resumed or parallel evaluation
        reproduce a serial one)."""

    def privileged_reasons(self) -> frozenset[str]:
        """The privileged reasons (`foci_core.parts.privileged.REASONS`) this part, as configured, reads
        simulator state under: what makes it a named upper bound (the `gt` estimator's
        `gt-pose`, the `render-ids` grounding's `gt-masks`). The pipeline grants these and the
        honest ones (scoring, failure labels) and no others; default: none."""
        return frozenset()


class Simulator(Part):
    """A physics simulator with a robot, one fixed camera and privileged state.

    Units: metres, radians; poses in the world frame. `execute` runs a joint trajectory at the
    controller's rate and returns the per-step states it passed through (so demos and episodes
    are recorded the same way).
    """

    config_class = SimulatorConfig

    @abc.abstractmethod
    def reset(self, task: TaskSpec, seed: int) -> Observation:
        """Start an episode of `task` with the given seed; return the first observation."""

    @abc.abstractmethod
    def observe(self, with_rgb: bool = False) -> Observation:
        """Render the camera and return its raw frame (`Observation.frame`: every valid pixel's
        world point and colour, with the renderer's segmentation behind the guard) plus the
        robot's and the objects' state. The clouds it gives are its own privileged cut of the
        frame: what a policy sees instead is what the recipe's grounding finds in the frame."""

    @abc.abstractmethod
    def object_poses(self) -> dict[str, Pose]:
        """Privileged world poses of the task objects."""

    @abc.abstractmethod
    def object_mesh(self, name: str) -> Mesh:
        """The mesh of a task object in its own frame (for registration and collision)."""

    @abc.abstractmethod
    def collision_objects(self) -> list[CollisionObject]:
        """Everything the robot may hit: table, task objects, fixtures; at current poses."""

    @abc.abstractmethod
    def qpos(self) -> np.ndarray:
        """Arm joint positions (without the fingers)."""

    @abc.abstractmethod
    def tcp_pose(self) -> Pose:
        """The tool centre point of the gripper in the world frame."""

    @abc.abstractmethod
    def gripper_closed(self) -> bool:
        """True after a close command, until the next open command."""

    def wrist_force(self) -> np.ndarray | None:
        """The external force (N, world frame, shape (3,)) on the hand, as a wrist force sensor
        reads it or a Panda estimates it from its joint torques: the grip's own squeeze is not
        in it, what a held object meets is. None where the simulator senses no force (the
        default); compliant tracking then refuses to run."""
        return None

    @abc.abstractmethod
    def execute(self, trajectory: JointTrajectory) -> dict[str, Any]:
        """Track `trajectory` step by step; return per-step records (tcp, qpos, gripper, objects)."""

    @abc.abstractmethod
    def set_gripper(self, closed: bool, steps: int = 20) -> dict[str, Any]:
        """Close or open the gripper while holding the arm still; return per-step records."""

    @abc.abstractmethod
    def is_grasping(self, name: str) -> bool:
        """Whether the gripper holds the named object."""

    @abc.abstractmethod
    def success(self) -> bool:
        """The task's own success check."""

    @abc.abstractmethod
    def expert_demo(self, task: TaskSpec, seed: int) -> Demo:
        """Run the task's scripted expert from a reset with `seed` and record a demo."""

    def current_demo(self, task: TaskSpec, seed: int) -> Demo | None:
        """The episode recorded since the last reset, as a demo (for plots of evaluation
        episodes); None where the simulator does not record one (the default)."""
        return None

    def gripper_width(self) -> float | None:
        """The opening between the fingers (m), as the gripper's own joint encoders read it: a
        grasp that closed on nothing closes all the way. None where the simulator does not say
        (the default)."""
        return None

    def episode_notes(self) -> dict[str, Any]:
        """What the simulator did to the episode since its reset beyond the task's own scene (a
        disturbance, say), for the episode's row; never shown to a policy. Default: nothing."""
        return {}

    def record_video(self, on: bool) -> None:
        """Keep frames of a render camera (a view for people) from the next reset on, for
        `evaluation.video_episodes`; `False` stops. The default records nothing."""

    def video(self) -> tuple[list[np.ndarray], float]:
        """The (H, W, 3) uint8 frames kept since the last reset, and their rate in frames per
        second of simulated time; none by default."""
        return [], 0.0

    def robot_description(self) -> dict[str, Path]:
        """Paths of the robot's URDF and SRDF, for kinematics and collision models."""
        raise PluginError(f"simulator {type(self).__name__} gives no robot description")

    def robot_base_pose(self) -> Pose:
        """World pose of the robot's base link (for the planner's `setup(..., base_pose=)`)."""
        # no silent identity: a wrong base puts every planned pose off by the base's offset
        raise PluginError(f"simulator {type(self).__name__} does not report its robot base pose")

    def close(self) -> None:
        """Free the simulator's resources."""


class Grounding(Part):
    """Finds, in one picture of the camera, each task object's points, the robot's own points and
    the rest of the scene: what a policy reads as `Observation.clouds`, `colors`, `robot_cloud`
    and `scene_cloud`.

    Its inputs are what a real robot has: the camera's world-frame cloud with colour and its
    calibration (`frame`), the robot's joint state and model (`robot`), the instruction's task
    objects (`task.objects`, `task.markers`) and their models (`models[name]`: the model a user
    scanned, None for a marker, which has no body). A grounding may keep state between calls
    within an episode (a held object carried with the TCP while the fingers hide it);
    `begin_episode(seed)` starts it afresh.
    """

    config_class = GroundingConfig

    @abc.abstractmethod
    def ground(self, frame: CameraFrame, robot: RobotState, task: TaskSpec, models: dict[str, Mesh | None]) -> Grounded:
        """Each task object's points and colours, the robot's points and the scene's, in `frame`."""


class Segmenter(Part):
    """Cuts a demo into one interaction segment per subtask ([t_start, t_goal])."""

    config_class = SegmenterConfig

    @abc.abstractmethod
    def segment(self, demo: Demo, task: TaskSpec) -> list[InteractionSegment]:
        """One segment per subtask of `task`, in order."""


class PoseEstimator(Part):
    """Estimates an object's world pose from an observation (and its mesh, where known)."""

    config_class = PoseEstimatorConfig

    @abc.abstractmethod
    def estimate(self, observation: Observation, name: str, mesh: Mesh | None = None) -> PoseEstimate:
        """The pose of object `name` in `observation`."""


class PointCloudEncoder(Part):
    """Builds a torch module mapping (B, N, 3) points to (B, K, D) tokens.

    `build()` returns the module; its `forward(points, mask_ratio=0.0)` drops that fraction of
    tokens at random (training only) and returns `(tokens, keep_mask)`. It also takes an optional
    `generator=` (a torch.Generator) so that the masking is reproducible.
    """

    config_class = PointCloudEncoderConfig

    @abc.abstractmethod
    def build(self, width: int) -> Any:
        """A torch.nn.Module with output width `width`."""


class TextEncoder(Part):
    """Embeds instructions into fixed vectors (frozen)."""

    config_class = TextEncoderConfig

    @property
    @abc.abstractmethod
    def dim(self) -> int:
        """Width of one embedding."""

    @abc.abstractmethod
    def encode(self, texts: Sequence[str]) -> np.ndarray:
        """(len(texts), dim) float32 embeddings; deterministic."""


class GoalHead(Part):
    """Builds the torch module that turns the fused context H into n relative poses.

    The module's `loss(h, target)` takes target (B, n, 9) (xyz + 6D) and returns a dict of
    scalar losses with key "total"; `predict(h, samples=1)` returns (B, samples, n, 9), the most
    likely mode first (an optional `generator=` seeds the sampling).
    """

    config_class = GoalHeadConfig

    @abc.abstractmethod
    def build(self, context_dim: int, horizon: int) -> Any:
        """A torch.nn.Module predicting `horizon` poses from a `context_dim` context."""


class MotionPlanner(Part):
    """Collision-free motion for the arm: to a TCP pose, and along TCP waypoints."""

    config_class = PlannerConfig

    @abc.abstractmethod
    def setup(self, robot: dict[str, Path], dt: float, base_pose: Pose | None = None) -> None:
        """Load the robot model (URDF/SRDF paths) and the controller's time step.

        `base_pose` is the robot base's world pose (None: the world origin); every pose the
        planner takes or returns is in the world frame.
        """

    @abc.abstractmethod
    def forward_kinematics(self, q: np.ndarray) -> Pose:
        """World TCP pose at arm joint positions `q`."""

    @abc.abstractmethod
    def inverse_kinematics(self, pose: Pose, seed: np.ndarray) -> np.ndarray | None:
        """Arm joint positions reaching `pose` with the TCP, nearest `seed`; None if none."""

    @abc.abstractmethod
    def plan_to_joints(
        self, start: np.ndarray, goal: np.ndarray, scene: PlanningScene, gripper_closed: bool = False
    ) -> PlanResult:
        """A collision-free, time-parameterised path from joint state `start` to joint state `goal`."""

    @abc.abstractmethod
    def plan_to_pose(
        self, start: np.ndarray, goal: Pose, scene: PlanningScene, gripper_closed: bool = False
    ) -> PlanResult:
        """A collision-free, time-parameterised path from joint state `start` to TCP `goal`."""

    @abc.abstractmethod
    def track(
        self, start: np.ndarray, waypoints: Pose, scene: PlanningScene, gripper_closed: bool = False
    ) -> PlanResult:
        """A joint path through the TCP waypoints (Cartesian tracking), collision checked. A
        failure may say how many waypoints, from the first, could be followed before it
        (`PlanResult.followed`); a push is then carried that far (`execution.partial_push`)."""

    def set_embodiment(self, embodiment: Embodiment | None) -> None:
        """The gripper mounted on the arm, whose geometry collision checks should use (after
        `setup`). The default ignores it: the planner checks the robot model's own hand."""


class Embodiment(Part):
    """A gripper: the offset between the canonical TCP and this gripper's TCP, and its geometry.

    Skills are learned in the canonical TCP frame (`foci_core.geometry.gripper`); `to_robot(T)` maps a
    canonical TCP pose to the pose the robot's own TCP frame must reach with this gripper,
    `from_robot` goes back. `robot` names the robot the gripper is on (the simulator's
    `RobotDescription.name`), None where any will do.
    """

    config_class = EmbodimentConfig
    robot: str | None = None

    @property
    @abc.abstractmethod
    def tcp_offset(self) -> Pose:
        """Canonical TCP expressed in this gripper's TCP frame."""

    def to_robot(self, canonical_tcp: Pose) -> Pose:
        return canonical_tcp @ self.tcp_offset.inv()

    def from_robot(self, robot_tcp: Pose) -> Pose:
        return robot_tcp @ self.tcp_offset

    def finger_geometry(self) -> list[CollisionObject]:
        """Collision shapes of the fingers in the TCP frame (empty: the robot model's own)."""
        return []

    def grasps(self, canonical_tcp: Pose, base: Pose) -> list[Pose]:
        """The ways this gripper takes a learned grasp (`canonical_tcp`: its waypoints, world
        frame), most preferred first, for a robot whose base stands at `base`. A parallel
        gripper holds an object between the same two faces however it is turned about its
        closing axis, so an arm that reaches less far may take the grasp tipped; the held
        object's offset is then read from where the hand ended up. The policy tries first
        those from which it can follow the held object's next moves. Default: as learned."""
        return [canonical_tcp]

    def gripper_cloud(self, count: int, seed: int = 0) -> np.ndarray:
        """(count, 3) points standing for the gripper as the source of a gripper-object
        interaction, in the canonical TCP frame: the canonical gripper's, which every skill is
        learned with (a gripper that differs from it is carried over by `tcp_offset`)."""

        return canonical_gripper_cloud(count, seed)


class Policy(Part):
    """Learns a task from demos and acts in the simulator, one episode at a time."""

    config_class = PolicyConfig

    def is_checkpoint(self, folder: Path) -> bool:
        """Whether `folder` holds what `load` takes, so that `foci eval --checkpoint FOLDER` can
        name a policy's own folder; the checkpoint's layout is the policy's. Default: never."""
        return False

    def segment(self, demos: list[Demo], task: TaskSpec) -> dict[int, list[InteractionSegment]] | None:
        """The interaction segments this policy learns `demos` by: demo seed -> one segment per
        subtask, found on the demos as the policy perceives them. The pipeline's `segments`
        stage records them in segments/<task>.json, and `train` gets that file's segments back
        as `segments`. None (the default): the policy learns without segments."""
        return None

    @abc.abstractmethod
    def train(
        self,
        demos: list[Demo],
        task: TaskSpec,
        out_dir: Path,
        progress: Callable[[dict[str, float]], None] | None = None,
    ) -> Path:
        """Fit to `demos`; write a checkpoint under `out_dir`; return its path. A policy whose
        `segment` gives segments takes them as the keyword `segments` (as `segment` returns
        them): what the `segments` stage recorded, so an edited record is what it learns."""

    def multitask(self) -> bool:
        """Whether this policy, as configured, learns every task of a recipe in one model
        (`train_tasks`) instead of one model per task (`train`)."""
        return False

    def train_tasks(
        self,
        demos: dict[str, list[Demo]],
        tasks: list[TaskSpec],
        out_dir: Path,
        progress: Callable[[dict[str, float]], None] | None = None,
    ) -> Path:
        """Fit one model to the demos of several tasks (an instruction selects the task); write
        one checkpoint under `out_dir` that `load` restores for any of them. A policy that
        segments takes `segments` too: task name -> what `segment` gave for that task."""
        raise PluginError(f"policy {type(self).__name__} learns one task at a time")

    @abc.abstractmethod
    def load(self, checkpoint: Path) -> None:
        """Restore what `train` (or `train_tasks`) wrote."""

    @abc.abstractmethod
    def run_episode(self, simulator: Simulator, task: TaskSpec, seed: int) -> EpisodeResult:
        """Reset the simulator with `seed`, act, and report the outcome."""


# Training samples are built by the pipeline from demos, segments, pose estimates and clouds.
SampleList = list[TrainingSample]
