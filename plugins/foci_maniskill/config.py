"""Parameters of the `maniskill` simulator (light imports only)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator

from foci_core.parts.config import SimulatorConfig

Vec3 = tuple[float, float, float]
DEFAULT_EYE: Vec3 = (0.55, 0.0, 0.5)  # the front camera faces the robot across the table
DEFAULT_TARGET: Vec3 = (-0.05, 0.0, 0.05)
# Object scales the tasks support: beyond these the gripper's 8 cm opening or a task's layout breaks.
OBJECT_SCALE_LIMITS = (0.7, 1.3)


class CameraConfig(SimulatorConfig):
    """The fixed front RGB-D camera (looks at the workspace from the side facing the robot)."""

    width: int = Field(320, ge=16, le=2048)
    height: int = Field(240, ge=16, le=2048)
    fov_deg: float = Field(55.0, gt=5.0, lt=170.0)  # vertical field of view
    # Where it stands and looks (world frame); None: the task's own placement (a task whose
    # objects the standard view misses sometimes has one), else DEFAULT_EYE / DEFAULT_TARGET.
    eye: Vec3 | None = None
    target: Vec3 | None = None
    near: float = Field(0.01, gt=0.0)
    far: float = Field(3.0, gt=0.0)
    depth_noise_std: float = Field(0.0, ge=0.0)  # metres, Gaussian along each ray
    min_points: int = Field(20, ge=0)  # a cloud with fewer points is reported empty
    colors: bool = True  # per-point colours (Observation.colors) from the same render


class BarrierConfig(SimulatorConfig):
    """A box standing across the way between two task objects, placed anew each episode."""

    between: tuple[str, str]  # task objects by their Foci names, e.g. [cube_a, cube_b]
    half_size: Vec3 = (0.01, 0.06, 0.08)  # metres: thickness along the line, width across, height
    fraction: float = Field(0.5, gt=0.0, lt=1.0)  # where along the line from the first to the second


class DisturbanceConfig(SimulatorConfig):
    """A task object moved (or, held, turned in the grasp) once during an episode, at `when`:
    after grasp number `step` (0: the first), at the start of subtask `step`, or after control
    step `step`. `object`: the target or source of the subtask under way then, or a task object
    by name. The shift (m, in a random direction on the table) and the yaw (deg, either way) are
    drawn from these ranges, seeded by the episode."""

    when: Literal["grasp", "segment_start", "step"] = "grasp"
    step: int = Field(0, ge=0)
    object: str = "target"
    shift: tuple[float, float] = (0.0, 0.0)
    yaw_deg: tuple[float, float] = (0.0, 0.0)

    @field_validator("shift", "yaw_deg")
    @classmethod
    def _range(cls, v: tuple[float, float]) -> tuple[float, float]:
        if not 0.0 <= v[0] <= v[1]:
            raise ValueError("must be [min, max] with 0 <= min <= max")
        return v


class PerturbationConfig(SimulatorConfig):
    """Scene changes for robustness studies; all zero = the benchmark's own scenes."""

    camera_position_offset: Vec3 = (0.0, 0.0, 0.0)  # metres, world frame
    camera_rotation_offset_deg: Vec3 = (0.0, 0.0, 0.0)  # roll, pitch, yaw of the camera
    # Loose boxes of random size and colour on the free part of the table, placed
    # anew each episode (seeded by the episode); obstacles for the arm and occluders for the camera.
    distractors: int = Field(0, ge=0, le=8)
    distractor_half_size: tuple[float, float] = (0.015, 0.035)  # metres, range of half extents
    distractor_clearance: float = Field(0.1, ge=0.0)  # metres from task objects and goal markers
    # Loose objects that look like a task object: its shape in another colour, or its colour in
    # another shape (`lookalikes.py`), drawn and placed anew each episode (seeded by it).
    lookalike_distractors: int = Field(0, ge=0, le=8)
    # The table top this much higher (+) or lower (-) relative to the robot: the robot base is
    # moved by the opposite amount, so the task's own scene and checks stay as they are.
    table_height_offset: float = Field(0.0, ge=-0.1, le=0.1)
    # The task objects built this many times their shipped size (scaled/articulated envs rebuild
    # them, and the success checks use the scaled sizes): one factor for every episode, or
    # [min, max] to draw one per episode, seeded by the episode.
    object_scale: float | tuple[float, float] = 1.0
    # The object models a policy gets under object_scale: "shipped", the task's objects at their
    # shipped size (what a user scanned once; the pose estimator fits the scale, see
    # pose_estimator.fit_scale), or "instance", this episode's scaled objects (the named upper
    # bound: a scan of every object as it is).
    object_models: Literal["shipped", "instance"] = "shipped"
    # Boxes across the way between task objects (a wall the arm must go around or over); the
    # policies are not told: they see it in the camera's scene cloud.
    barriers: list[BarrierConfig] = Field(default_factory=list)
    # COLOSSEUM's appearance changes, drawn anew each episode (seeded by it). The object models a
    # policy gets keep the shipped colours: a robot's meshes do not know how a part was painted.
    object_colour: bool = False  # every visual part of every task object gets a random colour
    table_texture: bool = False  # the table top gets a random two-colour check pattern
    lighting: bool = False  # the ambient and directional lights get a random brightness and tint
    # the world moving while the robot works (closed-loop studies): see DisturbanceConfig
    disturbance: DisturbanceConfig | None = None

    @field_validator("object_scale")
    @classmethod
    def _scale_range(cls, v: float | tuple[float, float]) -> float | tuple[float, float]:
        lo, hi = (v, v) if isinstance(v, (int, float)) else v
        if not OBJECT_SCALE_LIMITS[0] <= lo <= hi <= OBJECT_SCALE_LIMITS[1]:
            raise ValueError(
                f"object_scale must be a factor or [min, max] within "
                f"{OBJECT_SCALE_LIMITS[0]}..{OBJECT_SCALE_LIMITS[1]} (min <= max)"
            )
        return v

    @field_validator("distractor_half_size")
    @classmethod
    def _size_range(cls, v: tuple[float, float]) -> tuple[float, float]:
        if not 0.005 <= v[0] <= v[1] <= 0.08:
            raise ValueError("distractor_half_size must be (min, max) with 0.005 <= min <= max <= 0.08")
        return v


class VideoConfig(SimulatorConfig):
    """The render camera of episode videos (evaluation.video_episodes): a view for people,
    from the front-left, not one a policy sees."""

    width: int = Field(320, ge=16, le=1920, multiple_of=16)  # the MP4 codec wants multiples of 16
    height: int = Field(240, ge=16, le=1088, multiple_of=16)
    fov_deg: float = Field(55.0, gt=5.0, lt=170.0)
    eye: Vec3 = (0.55, 0.65, 0.6)
    target: Vec3 = (-0.15, 0.0, 0.2)
    every: int = Field(4, ge=1)  # a frame every this many control steps


class ManiSkillConfig(SimulatorConfig):
    # the robot: the Panda the experts drive, or ManiSkill's Fetch (a Panda-trained skill runs on
    # it with embodiment.type=fetch); see plugins/foci_maniskill/robots.py for where it stands
    robot: Literal["panda", "fetch"] = "panda"
    render_device: str = "auto"  # "auto", "cuda", or a SAPIEN device such as "pci:0"
    camera: CameraConfig = Field(default_factory=CameraConfig)
    video: VideoConfig = Field(default_factory=VideoConfig)
    perturbations: PerturbationConfig = Field(default_factory=PerturbationConfig)
    gripper_steps: int = Field(12, ge=1)  # control steps to close or open the gripper
    expert_planner: str = "fcl-rrt"  # planner the scripted experts use for free-space moves
    fresh_scene: bool = Field(
        True,
        description=(
            "rebuild the scene at every reset, so an episode depends on its seed alone (PhysX keeps "
            "contact and sleep state across a plain reset, and PegInsertionSide draws its peg at the "
            "last rebuild); off saves about 0.5 s per episode, but an episode then depends on the "
            "episodes run before it in the same process"
        ),
    )

    @field_validator("render_device")
    @classmethod
    def _device(cls, v: str) -> str:
        if v not in ("auto", "cuda") and not v.startswith(("pci:", "cuda:")):
            raise ValueError("render_device must be 'auto', 'cuda', 'cuda:N' or 'pci:...'")
        return v
