"""Data types that flow between the parts: tasks, observations, demos, segments, samples, plans.

Plain dataclasses over numpy arrays and `Pose`; no part's implementation is imported here.
Conventions: world frame is the simulator's; lengths in metres, angles in radians; time steps are
control steps of the simulator (its `control_freq`); a pose "of the gripper" is the TCP pose.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from foci_core.geometry.joints import Joint
from foci_core.geometry.se3 import Pose

GRIPPER = "gripper"  # the source name of a gripper-object interaction
ROBOT_BASE = "robot_base"  # a goal frame every robot knows: its own base


class InteractionKind(str, enum.Enum):
    """GOI: the gripper acts on an object (grasp, push). OOI: a held object acts on another."""

    GOI = "GOI"
    OOI = "OOI"


@dataclass(frozen=True)
class SubtaskSpec:
    """One interaction of a task, in order: `source` relates to `target` (a GOI: the gripper and
    an object; an OOI: a held object and another), the text `instruction` names it, and
    `gripper_event` says how it ends. Fields and examples: docs/plugins.md, "A task"."""

    kind: InteractionKind
    source: str  # GRIPPER for a GOI, else the held object's name
    target: str
    instruction: str
    # What the gripper does at the subtask's end: "close" (grasp), "open" (release) or "none"
    # (push, pull, turn: the subtask ends with the demo or the next event).
    gripper_event: str = "none"
    # A third frame, for subtasks in which the source moves another object without holding it
    # (a tool pulling a cube, a peg poking one): `moves` names that object and `goal` the frame
    # that decides where it must end (a task object, e.g. a goal marker, or ROBOT_BASE). The
    # interaction then relates the source to `moves` up to their contact; from there the source
    # carries it rigidly along the demonstrated direction in the goal frame to the demonstrated
    # place (as a grasp's T_ofs carries a held object).
    moves: str = ""
    goal: str = ""
    # The axes the source's relation to `moves` is learned in: "target", the moved object's own
    # (a peg squared up to the cube it pokes), or "goal", the goal frame's at the moved object's
    # place (a hook kept square to the robot whatever way the cube is turned).
    contact_frame: str = "target"
    # Other objects the source is meant to end up touching besides the target (the second cube
    # a pyramid's top rests on): their contact with the source is allowed as the target's is.
    touches: tuple[str, ...] = ()


# TaskSpec.grounding_difficulty: the paper's split of tasks by how hard their objects are to ground
GROUNDING_DIFFICULTIES = ("easy", "hard")


@dataclass(frozen=True)
class TaskSpec:
    """A task of a suite: which simulator environment it runs and what its subtasks are."""

    name: str
    suite: str
    env_id: str
    description: str
    subtasks: tuple[SubtaskSpec, ...]
    objects: tuple[str, ...]  # task objects the camera must see, by the names subtasks use
    robot: str = "panda"
    symmetries: dict[str, str] = field(default_factory=dict)  # object -> "cube" | "cylinder-z" ...
    # Objects the camera sees that have no body (a goal marker drawn on the table): their place is
    # the centre of their points, they are never obstacles and have no mesh.
    markers: tuple[str, ...] = ()
    # What the task's simulator needs to run it (for `maniskill`, a `foci_maniskill.ManiSkillTask`:
    # where each object is in the env, the robot, the scripted expert). Core passes it on unread,
    # so a task is one unit: registering it is all a simulator needs.
    runtime: Any = field(default=None, compare=False, repr=False)
    # Object -> the functional frame its interactions relate to (`foci_core.geometry.frames`: the hole of
    # a box, the head of a peg), found on the object's mesh; poses and meshes are given in it.
    frames: dict[str, str] = field(default_factory=dict)
    # Objects that move only along a joint of an articulation fixed to the world (a drawer, a
    # tap's lever): held, they are turned or drawn out, never lifted and carried.
    jointed: tuple[str, ...] = ()
    # How hard the task's objects are to ground from the camera (the paper's RLBench-18 split):
    # "easy", or "hard" for thin or small objects, heavy occlusion or symmetric geometry.
    grounding_difficulty: str = "easy"  # one of GROUNDING_DIFFICULTIES

    def jointed_pairs(self) -> list[tuple[str, str]]:
        """(part, anchor): each jointed object and what its subtasks move it against (a drawer and
        its cabinet), in subtask order: the two touch, and their models cannot overlap."""
        pairs: list[tuple[str, str]] = []
        for spec in self.subtasks:
            pair = (spec.source, spec.target)
            if spec.kind == InteractionKind.OOI and spec.source in self.jointed and GRIPPER not in pair:
                if pair not in pairs:
                    pairs.append(pair)
        return pairs

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "suite": self.suite,
            "env_id": self.env_id,
            "description": self.description,
            "robot": self.robot,
            "objects": list(self.objects),
            "symmetries": dict(self.symmetries),
            "markers": list(self.markers),
            "grounding_difficulty": self.grounding_difficulty,
            **({"frames": dict(self.frames)} if self.frames else {}),
            **({"jointed": list(self.jointed)} if self.jointed else {}),
            "subtasks": [
                {
                    "kind": s.kind.value,
                    "source": s.source,
                    "target": s.target,
                    "instruction": s.instruction,
                    "gripper_event": s.gripper_event,
                    **({"moves": s.moves, "goal": s.goal, "contact_frame": s.contact_frame} if s.moves else {}),
                    **({"touches": list(s.touches)} if s.touches else {}),
                }
                for s in self.subtasks
            ],
        }


@dataclass
class Mesh:
    vertices: np.ndarray  # (V, 3) in the object's own frame
    faces: np.ndarray  # (F, 3) int
    # (V, 3) uint8 sRGB colour of each vertex as an evenly lit camera would show it (brightness
    # aside), when the simulator knows it; the colour-aware registration scores with it.
    vertex_colors: np.ndarray | None = None
    # For a link of an articulated model (a drawer, a tap's lever): the joint that carries it on
    # another task object, as the model's URDF gives it; None for a free body.
    joint: Joint | None = None

    def geometry_key(self) -> bytes:
        """A digest of the vertices and faces: what a fit without colour depends on (caches of
        fits and of the shape's symmetries are keyed by it)."""
        import hashlib

        return hashlib.sha1(
            np.ascontiguousarray(self.vertices, np.float64).tobytes()
            + np.ascontiguousarray(self.faces, np.int64).tobytes()
        ).digest()


@dataclass
class CameraInfo:
    intrinsics: np.ndarray  # (3, 3)
    extrinsics: Pose  # camera-to-world, OpenCV convention (x right, y down, z forward)
    width: int
    height: int


@dataclass
class CameraFrame:
    """One picture of the camera as a real RGB-D camera gives it: every pixel with a valid depth,
    turned into a world point by the camera's calibration, with its colour. No render ids."""

    points: np.ndarray  # (N, 3) float64 world frame, every pixel with valid depth
    colors: np.ndarray | None  # (N, 3) uint8 sRGB, row by row with `points`; None without colour
    pixels: np.ndarray  # (N, 2) int32 (row, col) of each point in the image
    info: CameraInfo
    # The renderer's segmentation of these points (`foci_core.parts.privileged.GuardedSegmentation`),
    # where the simulator gives one: privileged, read only by the `render-ids` grounding.
    segmentation: Any = field(default=None, repr=False)


@dataclass
class Observation:
    """What a policy may see at one time step, plus privileged state kept for ground truth.

    `clouds`, `colors`, `scene_cloud` and `robot_cloud` are what the recipe's grounding found in
    `frame` (`foci_core.parts.grounding`): as a simulator gives them, before the pipeline grounds
    them, they are its own render-id cut, privileged ground truth like `object_poses`."""

    step: int
    clouds: dict[str, np.ndarray]  # object name -> (N, 3) world-frame points from the camera
    camera: CameraInfo | None
    tcp_pose: Pose
    gripper_closed: bool
    qpos: np.ndarray
    object_poses: dict[str, Pose]  # privileged: used by the `gt` estimator and for scoring
    rgb: np.ndarray | None = None  # (H, W, 3) uint8, only when asked for
    # object name -> (N, 3) uint8 sRGB colour of each point, row by row with `clouds[name]`;
    # None when the camera gives no colour.
    colors: dict[str, np.ndarray] | None = None
    # (M, 3) world points of everything else the camera sees (table, fixtures, clutter): not on
    # the robot, not on a task object; None when the simulator gives none. Obstacles for the
    # planner come from here when the planning scene is observed.
    scene_cloud: np.ndarray | None = None
    # (R, 3) world points on the robot's own body, which a robot finds by its model at its joint
    # state (its self-filter): they hide what is behind them, so a pose estimator does not
    # expect to see surface there; None when the simulator gives none.
    robot_cloud: np.ndarray | None = None
    # The raw camera picture the clouds above were found in (`foci_core.parts.interfaces.Grounding`);
    # None where the simulator gives none.
    frame: CameraFrame | None = None
    # the fingers' opening (m) as the gripper measures it, when the picture was taken; None
    # where the simulator (or an older demo file) gives none
    gripper_width: float | None = None


@dataclass
class RobotState:
    """What the robot knows of itself when a picture is taken: what a self-filter needs."""

    qpos: np.ndarray  # arm joint positions, as `Simulator.qpos()`
    tcp_pose: Pose
    gripper_closed: bool
    # the robot's model as `Simulator.robot_description()` gives it: a `RobotDescription`
    # (urdf, srdf, the joints held still at their values) or {"urdf": ..., "srdf": ...}
    description: RobotDescription | dict[str, Path]
    base_pose: Pose
    # the fingers' opening (m) as the gripper measures it (`Simulator.gripper_width`); None
    # where unknown (demos recorded before it was kept): a self-filter then finds it
    gripper_width: float | None = None


@dataclass
class Grounded:
    """What a grounding found in one picture: the fields of `Observation` of the same names."""

    clouds: dict[str, np.ndarray]  # task object -> (N, 3) world points
    colors: dict[str, np.ndarray] | None  # task object -> (N, 3) uint8, row by row with clouds
    robot_cloud: np.ndarray | None  # (R, 3) points on the robot's own body
    scene_cloud: np.ndarray | None  # (M, 3) everything else: table, fixtures, clutter


@dataclass
class Demo:
    """One demonstration: per-step robot and object state, plus observations at key frames."""

    task: str
    seed: int
    tcp_poses: Pose  # (T,)
    gripper_closed: np.ndarray  # (T,) bool
    qpos: np.ndarray  # (T, dof)
    object_poses: dict[str, Pose]  # name -> (T,)
    subtask_ends: list[int]  # t_g of each subtask, from gripper events or the last step
    observations: dict[int, Observation]  # at the first frame and at each subtask start
    success: bool
    meta: dict[str, Any] = field(default_factory=dict)
    meshes: dict[str, Mesh] = field(default_factory=dict)  # task objects, in their own frames
    actions: np.ndarray | None = None  # (T-1, A) controller actions that produced the steps
    # The simulator's whole state at every step, as ManiSkill's trajectory files keep it (e.g.
    # "actors/cube" -> (T, 13), "articulations/panda" -> (T, D)): what its replay tool sets with
    # --use-env-states. True state, so privileged (behind the guard in a policy's demos).
    env_states: Mapping[str, np.ndarray] | None = None

    @property
    def length(self) -> int:
        return len(self.tcp_poses)

    def source_poses(self, name: str) -> Pose:
        return self.tcp_poses if name == GRIPPER else self.object_poses[name]


@dataclass
class InteractionSegment:
    """The interval [t_start, t_goal] of one subtask and its relative motion."""

    subtask_index: int
    kind: InteractionKind
    source: str
    target: str
    instruction: str
    t_start: int
    t_goal: int
    change_points: list[int]
    segmenter: str
    rel_poses: Pose | None = None  # (n,) T_rel = T_tgt^-1 T_src at n waypoints, once sampled

    @property
    def length(self) -> int:
        return self.t_goal - self.t_start

    def to_dict(self) -> dict[str, Any]:
        return {
            "subtask": self.subtask_index,
            "kind": self.kind.value,
            "source": self.source,
            "target": self.target,
            "instruction": self.instruction,
            "t_start": int(self.t_start),
            "t_goal": int(self.t_goal),
            "length": int(self.length),
            "change_points": [int(c) for c in self.change_points],
            "segmenter": self.segmenter,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> InteractionSegment:
        """The segment `to_dict` wrote (KeyError, ValueError or TypeError where it is not one)."""
        return cls(
            subtask_index=int(data["subtask"]),
            kind=InteractionKind(data["kind"]),
            source=str(data["source"]),
            target=str(data["target"]),
            instruction=str(data["instruction"]),
            t_start=int(data["t_start"]),
            t_goal=int(data["t_goal"]),
            change_points=[int(c) for c in data.get("change_points", [])],
            segmenter=str(data["segmenter"]),
        )


@dataclass
class PoseEstimate:
    pose: Pose
    confidence: float  # in [0, 1]; 1 for ground truth
    info: dict[str, Any] = field(default_factory=dict)


@dataclass
class TrainingSample:
    """(P_src, P_tgt, instruction, tau_rel): the model's input and target for one subtask."""

    task: str
    kind: InteractionKind
    instruction: str
    source_cloud: np.ndarray  # (N, 3) in the source's canonical frame
    target_cloud: np.ndarray  # (N, 3) in the target's canonical frame
    rel_traj: Pose  # (n,) source in the target frame
    source_in_target: Pose | None = None  # at observation time, for the pose-feature ablation
    demo_seed: int = 0
    obs_step: int = 0


@dataclass(frozen=True)
class RobotDescription:
    """What a planner needs to model a robot: its URDF/SRDF and which of its joints it moves.

    Only the `arm_joints` move; every other joint (fingers, a mobile base, a torso, a head) is
    held at its value in `joint_positions` (a joint missing there: 0). `tcp_frame` is the URDF
    frame whose pose is "the TCP" (the robot's own tool frame; `Embodiment.tcp_offset` relates
    it to the canonical TCP). `gripper_links` are the links of the hand, allowed to touch what
    it grasps; `finger_joints` open and close it. `acceleration_limits` (rad/s^2, one per arm
    joint) bound the time parameterisation, as URDFs give only velocities.
    """

    name: str
    urdf: Path
    srdf: Path | None
    arm_joints: tuple[str, ...]
    tcp_frame: str
    gripper_links: tuple[str, ...]
    acceleration_limits: tuple[float, ...]
    finger_joints: tuple[str, ...] = ()
    joint_positions: tuple[tuple[str, float], ...] = ()  # (joint, value) pairs: hashable

    def held(self) -> dict[str, float]:
        return dict(self.joint_positions)

    def with_joint_positions(self, positions: dict[str, float]) -> RobotDescription:
        merged = {**self.held(), **{k: float(v) for k, v in positions.items()}}
        return replace(self, joint_positions=tuple(sorted(merged.items())))


@dataclass
class JointTrajectory:
    """Joint positions at the controller's rate; gripper command per step (True = closed)."""

    positions: np.ndarray  # (K, dof_arm)
    gripper_closed: np.ndarray  # (K,) bool
    dt: float

    def __len__(self) -> int:
        return len(self.positions)


class PlanFailure(str, enum.Enum):
    NO_IK = "no_ik"
    START_IN_COLLISION = "start_in_collision"
    GOAL_IN_COLLISION = "goal_in_collision"
    TIMEOUT = "timeout"
    TRACKING_DISCONTINUITY = "tracking_discontinuity"
    PATH_IN_COLLISION = "path_in_collision"
    INVALID_INPUT = "invalid_input"  # e.g. a start outside the joint limits


@dataclass
class PlanResult:
    success: bool
    trajectory: JointTrajectory | None = None
    failure: PlanFailure | None = None
    message: str = ""
    planning_time: float = 0.0
    # a failed `track`: how many of its waypoints, from the first, the arm can follow in full
    # before the failure (0 where the planner does not say); a caller may follow those alone
    followed: int = 0

    @classmethod
    def fail(cls, failure: PlanFailure, message: str = "", planning_time: float = 0.0, followed: int = 0) -> PlanResult:
        return cls(False, None, failure, message, planning_time, followed)


@dataclass
class CollisionObject:
    """An obstacle for the planner: a mesh (or a box given by half extents) at a world pose."""

    name: str
    pose: Pose
    mesh: Mesh | None = None
    box_half_extents: np.ndarray | None = None


@dataclass
class PlanningScene:
    obstacles: list[CollisionObject] = field(default_factory=list)
    attached: CollisionObject | None = None  # held object; its pose is relative to the TCP
    allowed_contacts: set[tuple[str, str]] = field(default_factory=set)
    # The hand's opening (m, between the fingers) as its encoders read it; None: the robot
    # model's own (an open hand). Fingers closed on a thin object sit far inside an open hand's.
    finger_opening: float | None = None


class EpisodeFailure(str, enum.Enum):
    POSE_ESTIMATE = "pose_estimate"
    PLANNING = "planning"
    GRASP = "grasp"
    EXECUTION = "execution"


@dataclass
class EpisodeResult:
    task: str
    seed: int
    success: bool
    failure: EpisodeFailure | None = None
    reason: str = ""
    seconds: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "task": self.task,
            "seed": int(self.seed),
            "success": bool(self.success),
            "failure": self.failure.value if self.failure else None,
            "reason": self.reason,
            "seconds": round(float(self.seconds), 3),
            **({"info": self.info} if self.info else {}),
        }
