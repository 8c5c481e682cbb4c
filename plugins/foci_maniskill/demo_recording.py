"""Demonstrations: a scripted expert's episode, or the episode since the last reset, recorded as a Foci
demo (ManiSkill's trajectory layout: actions, env states, the make and env kwargs a replay needs)."""

from __future__ import annotations

import time

import numpy as np

from foci_core.errors import PluginError
from foci_core.parts.grounding import description_record
from foci_core.types import (
    Demo,
    JointTrajectory,
    TaskSpec,
)

from . import backend

# held still after an expert finishes, before its success check (10 would lose a peg-insertion
# seed whose jammed peg slides back out, 5 one scaled stack-cube seed whose cube still rocks)
EXPERT_SETTLE_STEPS = 5
EXPERT_SETTLE_ROUNDS = 5  # at most this many rounds of settle steps while the task check fails
MAX_EPISODE_STEPS = 100_000  # episodes end when the policy or expert stops, not on a step count


class DemoRecording:
    """Methods of `ManiSkillSimulator`, kept apart (see the module's docstring)."""

    # ------------------------------------------------------------------ demos
    def expert_demo(self, task: TaskSpec, seed: int) -> Demo:
        from .experts import run_expert
        from .motion import expert_planner

        if self._robot.name != "panda":
            raise PluginError(
                f"the scripted experts drive the Panda, not simulator.robot={self._robot.name}: "
                "record demos with the Panda; a policy trained on them runs on "
                f"{self._robot.name} with --set simulator.robot={self._robot.name} "
                f"--set embodiment.type={self._robot.name}"
            )
        started = time.perf_counter()
        self.reset(task, seed)
        self.expert_failure = ""
        run_expert(self, task, expert_planner(self, self.config.expert_planner, seed))
        # let things come to rest so the env's static checks apply; a placed object still
        # moving a little faster than the check allows (1 cm/s) gets a few steps more, up to a limit
        steps = EXPERT_SETTLE_STEPS
        for _ in range(EXPERT_SETTLE_ROUNDS):
            self.execute(
                JointTrajectory(np.repeat(self.commanded_qpos()[None], steps, 0), np.full(steps, self._closed), self.dt)
            )
            if self.expert_failure or self.success():
                break
        self.mark_subtask_start()  # the last frame: where things ended, as a camera saw it
        return self.current_demo(task, seed, seconds=time.perf_counter() - started)

    def current_demo(self, task: TaskSpec, seed: int, seconds: float = 0.0) -> Demo:
        """The episode recorded since the last reset, as a demo."""
        rec = self._records(0)
        ends = subtask_ends(task, self._events, len(self._log))
        return Demo(
            task=task.name,
            seed=int(seed),
            tcp_poses=rec["tcp"],
            gripper_closed=rec["gripper_closed"],
            qpos=rec["qpos"],
            object_poses=rec["objects"],
            subtask_ends=ends,
            observations=dict(self._observations),
            success=self.success(),
            meshes={n: self.object_mesh(n) for n in self._bodies()},
            actions=np.array(self._actions, np.float32).reshape(len(self._actions), self._action_size()),
            env_states={k: np.stack([r["state"][k] for r in self._log]) for k in self._log[0]["state"]},
            meta={
                "env_id": self._env_id(task),
                "robot_uid": self._uid,
                "robot_base_pose": self.robot_base_pose().matrix.tolist(),
                # the robot's model, for a grounding's self-filter on the recorded frames
                "robot_description": description_record(self.robot_description()),
                # what a replay of the file needs besides each episode's env_kwargs
                # (rendering none: ManiSkill cannot name a software Vulkan device, and a
                # replay by actions or states renders nothing; docs/simulation.md)
                "make_kwargs": {**backend.MAKE_KWARGS, "robot_uids": self._uid, "render_backend": "none"},
                "max_episode_steps": MAX_EPISODE_STEPS,
                **({"env_kwargs": {"object_scale": self.env.object_scale}} if self._perturber.scales else {}),
                "control_mode": "pd_joint_pos",
                "control_freq": int(self.env.control_freq),
                "sim_freq": int(self.env.sim_freq),
                "seconds": round(seconds, 3),
                "events": [[int(i), e] for i, e in self._events],
                **({"expert_failure": self.expert_failure} if self.expert_failure else {}),
                **(
                    {"perturbations": self.config.perturbations.model_dump(mode="json")}
                    if self._perturber.active
                    else {}
                ),
                "versions": backend.versions(),
            },
        )


def subtask_ends(task: TaskSpec, events: list[tuple[int, str]], length: int) -> list[int]:
    """t_g of each subtask: the step before its gripper event fired, else the demo's last step."""
    ends, cursor = [], 0
    for sub in task.subtasks:
        t = length - 1
        if sub.gripper_event in ("close", "open"):
            for k in range(cursor, len(events)):
                if events[k][1] == sub.gripper_event:
                    t, cursor = events[k][0], k + 1
                    break
        ends.append(int(t))
    return ends
