"""The `maniskill` simulator: ManiSkill3 tasks on CPU physics with the Panda (or ManiSkill's Fetch,
`robot: fetch`) and a front camera."""

from __future__ import annotations

from typing import Any

import numpy as np

from foci_core.errors import PluginError
from foci_core.geometry.frames import frame_offset
from foci_core.geometry.se3 import Pose
from foci_core.parts.interfaces import Simulator
from foci_core.running import stopwatch
from foci_core.types import (
    CameraInfo,
    CollisionObject,
    JointTrajectory,
    Mesh,
    Observation,
    TaskSpec,
)

from . import backend
from .camera import FrontCamera, VideoCamera
from .config import DEFAULT_EYE, DEFAULT_TARGET, ManiSkillConfig
from .demo_recording import MAX_EPISODE_STEPS, DemoRecording
from .disturbance import Disturber
from .lookalikes import LOOKALIKE_PREFIX
from .object_models import ObjectModels
from .perturbations import BARRIER_PREFIX, DISTRACTOR_PREFIX, Perturber
from .robot_readings import RobotReadings
from .robots import ROBOTS, place
from .sapien_bodies import entity_ids, physx_component, pose_of
from .taskdef import ManiSkillTask, runtime_of

OPEN, CLOSED = 1.0, -1.0  # pd_joint_pos gripper action
ARM_DOF = 7
_NOISE_STREAM = 7_919  # keeps camera noise independent of anything else seeded with `seed`


class ManiSkillSimulator(ObjectModels, RobotReadings, DemoRecording, Simulator):
    """ManiSkill3 (SAPIEN) on the CPU physics backend: Panda or Fetch, pd_joint_pos, one front
    RGB-D camera. Only the arm moves: a Fetch's base, torso and head are held where they start."""

    config_class = ManiSkillConfig

    def __init__(self, config: ManiSkillConfig | None = None):
        super().__init__(config)
        self._env = None
        self._task: TaskSpec | None = None  # the task whose env is open
        self._runtime: ManiSkillTask | None = None  # and its runtime
        self._camera: FrontCamera | None = None
        self._camera_scene = None
        self._recording = False  # keep video frames (evaluation.video_episodes)
        self._video_camera: VideoCamera | None = None
        self._frames: list[np.ndarray] = []
        self._perturber = Perturber(self.config.perturbations)
        self._disturber = Disturber()
        self._robot = ROBOTS[self.config.robot]
        self._arm: list[int] = []  # indices of the arm joints in the robot's qpos
        self._still_parts: list = []  # pd_joint_pos parts that hold still (Fetch's body, base)
        self._still_at: list[np.ndarray] = []  # where each holds its joints
        self._object_frames: dict[str, Pose] = {}  # object -> its functional frame in its body's frame
        self._uid = ""
        self._closed = False
        self._rng = np.random.default_rng(0)
        self._log: list[dict[str, Any]] = []
        self._actions: list[np.ndarray] = []
        self._events: list[tuple[int, str]] = []
        self._observations: dict[int, Observation] = {}
        self.expert_failure = ""  # why the last expert stopped early, if it did

    # ------------------------------------------------------------------ set-up
    def _env_id(self, task: TaskSpec) -> str:
        """The env to make: the task's own, or its scaled variant under the object-scale perturbation."""
        if not self._perturber.scales:
            return task.env_id
        scaled = runtime_of(task).scaled_env_id
        if scaled is None:
            raise PluginError(
                f"task '{task.name}' ({task.env_id}) has no scaled variant, so "
                "perturbations.object_scale must be 1 for it"
            )
        return scaled

    def _robot_uid(self, task: TaskSpec) -> str:
        """The ManiSkill robot of this task: the task's own Panda, or the configured robot where
        the task's env supports it."""
        uid = self._robot.uid
        if uid is None:
            return runtime_of(task).robot_uid
        supported = backend.supported_robots(self._env_id(task))
        if supported is not None and uid not in supported:
            raise PluginError(
                f"task '{task.name}' ({task.env_id}) does not run with "
                f"simulator.robot={self._robot.name}; its env supports: {', '.join(supported)}"
            )
        return uid

    def _open(self, task: TaskSpec, scale: float) -> None:
        runtime = runtime_of(task)
        if self._task is not None and self._task.env_id == task.env_id and self._runtime == runtime:
            return
        self.close()
        runtime.register_envs(task.name)
        kwargs = {"object_scale": scale} if self._perturber.scales else {}
        uid = self._robot_uid(task)
        self._env = backend.open_env(
            self._env_id(task),
            render_device=self.config.render_device,
            robot_uids=uid,
            max_episode_steps=MAX_EPISODE_STEPS,
            **kwargs,
        )
        self._task, self._runtime = task, runtime
        self._uid = uid
        self._heap_settled = False  # until this env's first scene stands (backend.settle_heap)
        self._bind_robot()

    def _bind_robot(self) -> None:
        """Find the arm's joints and the controller parts that hold still; again after every
        reset, as a reconfiguring one builds the robot anew."""
        agent = self.env.agent
        names = [j.name for j in agent.robot.active_joints]
        arm = getattr(agent, "arm_joint_names", None) or names[:ARM_DOF]
        self._arm = [names.index(n) for n in arm]
        parts = agent.controller.controllers
        if list(parts)[:2] != ["arm", "gripper"]:
            raise PluginError(
                f"robot '{self._uid}': pd_joint_pos has parts {list(parts)}, expected arm and gripper first"
            )
        self._still_parts = [c for name, c in parts.items() if name not in ("arm", "gripper")]

    @property
    def env(self):
        if self._env is None:
            raise PluginError("the simulator has no episode yet: call reset(task, seed) first")
        return self._env.unwrapped

    @property
    def dt(self) -> float:
        return 1.0 / self.env.control_freq

    def _actor(self, name: str):
        try:
            attribute = self._runtime.objects[name]
        except KeyError:
            raise PluginError(
                f"task '{self._task.name}' has no object '{name}'; objects: {', '.join(self._runtime.objects)}"
            ) from None
        try:
            return getattr(self.env, attribute)
        except AttributeError:
            raise PluginError(
                f"task '{self._task.name}': its object '{name}' names the env attribute "
                f"'{attribute}', which {self._task.env_id} does not have"
            ) from None

    def _ensure_camera(self) -> FrontCamera:
        scene = self.env.scene.sub_scenes[0]
        if self._camera is None or self._camera_scene is not scene:  # rebuilt by a reconfigure
            with stopwatch.part("camera set-up"):
                self._camera = FrontCamera(scene, self._camera_config(), self.config.perturbations)
            self._video_camera = None
            self._camera_scene = scene
        return self._camera

    def _keep_frame(self) -> None:
        if not self._recording or (len(self._log) - 1) % self.config.video.every:
            return
        self._ensure_camera()
        if self._video_camera is None:
            self._video_camera = VideoCamera(self._camera_scene, self.config.video)
        self._frames.append(self._video_camera.frame())

    def record_video(self, on: bool) -> None:
        """Keep a render-camera frame every `video.every` control steps from the next reset on."""
        self._recording, self._frames = bool(on), []

    def video(self) -> tuple[list[np.ndarray], float]:
        return list(self._frames), float(self.env.control_freq) / self.config.video.every if self._frames else 0.0

    def _camera_config(self):
        """The recipe's camera, placed where the task wants it unless the recipe places it."""
        config = self.config.camera
        eye, target = self._runtime.camera or (DEFAULT_EYE, DEFAULT_TARGET)
        return config.model_copy(update={"eye": tuple(config.eye or eye), "target": tuple(config.target or target)})

    # ------------------------------------------------------------------ episode
    @stopwatch.timed("reset")
    def reset(self, task: TaskSpec, seed: int) -> Observation:
        self.place_scene(task, seed)
        with stopwatch.part("render"):
            obs = self.observe()
        self._observations = {0: obs}
        return obs

    def place_scene(self, task: TaskSpec, seed: int) -> None:
        """The episode's scene as `reset` sets it, without its first picture: for checks of where
        things stand (`object_poses`, `camera_info`) over many seeds, where the picture is most
        of a reset's time. `reset` goes on to take it."""
        scale = self._perturber.object_scale(seed)
        self._open(task, scale)
        rescale = self._perturber.scales and self.env.object_scale != scale
        if rescale:  # rebuild the objects at this size
            self.env.object_scale = scale
        if rescale or self.config.fresh_scene or self._perturber.rebuilds:
            # A plain reset teleports bodies but leaves PhysX's hidden state (contact caches, sleep
            # timers, drive targets) as the last episode left it: the same seed then played out
            # micrometres to millimetres apart depending on what ran before (see `fresh_scene`).
            self._env.reset(seed=int(seed), options={"reconfigure": True})
        else:
            self._env.reset(seed=int(seed))
        if not self._heap_settled:
            backend.settle_heap()
            self._heap_settled = True
        self._bind_robot()
        place(self.env, self._robot)
        # the task's functional frames, found on this episode's meshes (a hole drawn anew)
        self.forget_body_meshes()
        self._object_frames = {n: frame_offset(kind, self._body_mesh(n)) for n, kind in task.frames.items()}
        self._still_at = [c.qpos[0].cpu().numpy().astype(float) for c in self._still_parts]
        self._perturber.apply(
            self.env,
            seed,
            self._keep_free(),
            {n: p.translation for n, p in self.object_poses().items()},
            {n: (self._actor(n), physx_component(self._actor(n))) for n in self._bodies()},
        )
        self._disturber.begin(task, seed, self.config.perturbations.disturbance)
        self._closed = False
        self._rng = np.random.default_rng([int(seed), _NOISE_STREAM])
        self._log = [self._record()]
        self._actions: list[np.ndarray] = []
        self._events = []
        self._frames = []
        self._observations = {}
        self._keep_frame()

    def camera_info(self) -> CameraInfo:
        """The front camera's intrinsics and pose, as the next picture will have them."""
        return self._ensure_camera().info()

    def _keep_free(self) -> list[tuple[np.ndarray, float]]:
        """(World xy, radius) discs a distractor must stay out of: each task object's footprint,
        every other actor of the task (goal markers), the straight lines between the task
        objects, where things get moved, and whatever else the env says it will sweep."""
        discs = [
            (pose_of(a.pose.raw_pose).translation[:2], 0.0)
            for name, a in self.env.scene.actors.items()
            if name not in ("ground", "table-workspace")
            and not name.startswith((DISTRACTOR_PREFIX, BARRIER_PREFIX, LOOKALIKE_PREFIX))
        ]
        poses = self.object_poses()
        centres = [p.translation[:2] for p in poses.values()]
        for name, pose in poses.items():
            if name in self._task.markers:
                continue  # drawn on the table: its actor's centre is kept free above
            radius = float(np.max(np.linalg.norm(self._instance_mesh(name).vertices[:, :2], axis=1)))
            discs.append((pose.translation[:2], radius))
        for i, a in enumerate(centres):
            for b in centres[i + 1 :]:
                discs.extend((a + (b - a) * t, 0.0) for t in np.linspace(0.0, 1.0, 6))
        swept = getattr(self.env, "foci_swept_xy", None)  # e.g. where an opened drawer will be
        if callable(swept):
            discs.extend((np.asarray(xy, float), 0.0) for xy in swept())
        return discs

    def _record(self) -> dict[str, Any]:
        return {
            "tcp": self.tcp_pose().matrix,
            "qpos": self.qpos(),
            "gripper": self._closed,
            "objects": {n: p.matrix for n, p in self.object_poses().items()},
            "state": self._env_state(),
        }

    def _env_state(self) -> dict[str, np.ndarray]:
        """The env's whole state now, keyed as ManiSkill's trajectory files nest it ("actors/cube"),
        so that its replay tool can set it again (`--use-env-states`); well under a millisecond."""
        state = self.env.get_state_dict()
        return {
            f"{kind}/{name}": np.asarray(value[0].cpu().numpy() if hasattr(value, "cpu") else value[0], np.float32)
            for kind, group in state.items()
            for name, value in group.items()
        }

    def observe(self, with_rgb: bool = False) -> Observation:
        camera = self._ensure_camera()
        ids = {n: entity_ids(self._actor(n)) for n in self._runtime.objects}
        shot = camera.capture(
            ids, self._rng, with_rgb=with_rgb, not_scene_ids=self._not_scene_ids(), robot_ids=self._robot_ids()
        )
        return Observation(
            step=len(self._log) - 1,
            clouds=shot.clouds,
            camera=camera.info(),
            tcp_pose=self.tcp_pose(),
            gripper_closed=self._closed,
            qpos=self.qpos(),
            object_poses=self.object_poses(),
            rgb=shot.image,
            colors=shot.colors,
            scene_cloud=shot.scene,
            robot_cloud=shot.robot,
            frame=shot.frame,
            gripper_width=self.gripper_width(),
        )

    def _robot_ids(self) -> list[int]:
        """Render ids of the robot's own links."""
        return [i for link in self.env.agent.robot.links for i in entity_ids(link)]

    def _not_scene_ids(self) -> list[int]:
        """Render ids kept out of the scene cloud: the robot's own links (a robot knows its body
        and filters it out) and what the env hides from observations (goal sites)."""
        ids = self._robot_ids()
        for hidden in getattr(self.env, "_hidden_objects", []):
            for part in getattr(hidden, "links", None) or [hidden]:  # an articulation, or an actor
                ids.extend(entity_ids(part))
        return ids

    def task_objects(self) -> list[str]:
        return list(self._runtime.objects)

    def object_poses(self) -> dict[str, Pose]:
        """Each task object's pose: of its functional frame where the task declares one."""
        poses = self.body_poses()
        return {n: p @ self._object_frames[n] if n in self._object_frames else p for n, p in poses.items()}

    def body_poses(self) -> dict[str, Pose]:
        """The bodies' own poses, as the simulator keeps them (the experts servo on these)."""
        return {n: pose_of(self._actor(n).pose.raw_pose) for n in self._runtime.objects}

    def _bodies(self) -> list[str]:
        """The task objects that have a body (all but the markers)."""
        return [n for n in self._runtime.objects if n not in self._task.markers]

    def collision_objects(self) -> list[CollisionObject]:
        """Task objects under their task names, then every other actor (table, fixtures)."""
        from mani_skill.utils.geometry.trimesh_utils import get_component_mesh

        poses = self.object_poses()
        out = [CollisionObject(n, poses[n], self._instance_mesh(n)) for n in self._bodies()]
        task_ids = {i for n in self._runtime.objects for i in entity_ids(self._actor(n))}
        for name, actor in self.env.scene.actors.items():
            if name == "ground" or set(entity_ids(actor)) & task_ids:
                continue  # the ground is an infinite plane below the table
            mesh = get_component_mesh(physx_component(actor), to_world_frame=False)
            if mesh is None:
                continue
            out.append(
                CollisionObject(
                    name,
                    pose_of(actor.pose.raw_pose),
                    Mesh(np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64)),
                )
            )
        return out

    def is_grasping(self, name: str) -> bool:
        return bool(self.env.agent.is_grasping(self._actor(name))[0])

    def success(self) -> bool:
        return bool(self.env.evaluate()["success"][0])

    # ------------------------------------------------------------------ acting
    def _step(self, q_arm: np.ndarray, closed: bool) -> None:
        action = np.concatenate([np.asarray(q_arm, float), [CLOSED if closed else OPEN]])
        if self._still_parts:
            action = np.concatenate([action, self._hold_still()])
        with stopwatch.part("physics"):
            backend.step_action(self._env, action.astype(np.float32))
        self._actions.append(action)
        self._closed = bool(closed)
        self._log.append(self._record())
        self._keep_frame()

    def _action_size(self) -> int:
        """Arm, gripper, and (a Fetch's) body and base: the pd_joint_pos action ManiSkill replays."""
        return ARM_DOF + 1 + sum(int(np.prod(p.action_space.shape)) for p in self._still_parts)

    def _hold_still(self) -> np.ndarray:
        """The action of the parts that do not move: a part of joint-position deltas (Fetch's
        torso and head) steers back to where it started, a velocity part (its base, which
        `robots.place` anchors) commands zero."""
        out = []
        for part, start in zip(self._still_parts, self._still_at):
            n = int(np.prod(part.action_space.shape))
            if getattr(part.config, "use_delta", False) and len(start) == n:
                now = part.qpos[0].cpu().numpy().astype(float)
                low, high = part.action_space.low, part.action_space.high
                out.append(np.clip(start - now, low, high))
            else:
                out.append(np.zeros(n))
        return np.concatenate(out)

    def _records(self, start: int) -> dict[str, Any]:
        part = self._log[start:]
        names = list(self._runtime.objects)
        return {
            "tcp": Pose(np.stack([r["tcp"] for r in part])) if part else Pose.identity((0,)),
            "qpos": np.array([r["qpos"] for r in part]).reshape(len(part), ARM_DOF),
            "gripper_closed": np.array([r["gripper"] for r in part], bool),
            "objects": {n: Pose(np.stack([r["objects"][n] for r in part])) for n in names} if part else {},
        }

    @stopwatch.timed("tracking")
    def execute(self, trajectory: JointTrajectory) -> dict[str, Any]:
        positions = np.asarray(trajectory.positions, float)
        if positions.ndim != 2 or positions.shape[1] != ARM_DOF:
            raise PluginError(f"joint trajectory must be (K, {ARM_DOF}); got {positions.shape}")
        start, events = len(self._log), len(self._events)
        for q, closed in zip(positions, np.asarray(trajectory.gripper_closed, bool)):
            if closed != self._closed:
                self._events.append((len(self._log) - 1, "close" if closed else "open"))
            self._step(q, closed)
            disturber = self._disturber
            if disturber.active and (disturber.config.when == "step" or disturber.waiting is not None):
                self._disturb(None)
        for _, event in self._events[events:]:  # a grasp or release has run its steps
            self._disturb(event)
        return self._records(start)

    def _disturb(self, event: str | None) -> None:
        """The `disturbance` perturbation, where it falls now (`disturbance.py`)."""
        step = len(self._log) - 1
        if not self._disturber.due(step, event):
            return
        self._disturber.apply(
            step, self._actor, lambda n: self.body_poses()[n], self.is_grasping, self.tcp_pose(), self.body_poses()
        )
        self._log[-1] = self._record()  # the step's record shows the object where it is now

    def episode_notes(self) -> dict[str, Any]:
        """What the simulator did to this episode beyond the task's own scene (the disturbance,
        the look-alike distractors)."""
        record = self._disturber.record
        notes: dict[str, Any] = {"disturbance": dict(record)} if record is not None else {}
        if self._perturber.lookalikes.active:
            notes["lookalikes"] = [dict(r) for r in self._perturber.lookalikes.record]
        return notes

    def set_gripper(self, closed: bool, steps: int | None = None) -> dict[str, Any]:
        steps = self.config.gripper_steps if steps is None else steps
        hold = self.commanded_qpos()
        return self.execute(JointTrajectory(np.repeat(hold[None], steps, 0), np.full(steps, closed), self.dt))

    def commanded_qpos(self) -> np.ndarray:
        """The arm's current joint target (not its sagging measured state) to hold still."""
        target = self.env.agent.controller.controllers["arm"]._target_qpos
        return target[0].cpu().numpy().astype(float)

    def mark_subtask_start(self) -> None:
        """Render an observation now and keep it in the demo (each subtask's start, the end)."""
        self._observations[len(self._log) - 1] = self.observe()

    def close(self) -> None:
        if self._env is not None:
            self._env.close()
        self._env = None
        self._task = None
        self._runtime = None
        self._camera = None
        self._video_camera = None
        self._camera_scene = None
