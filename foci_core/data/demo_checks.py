"""A loaded demo checked before use: finite poses, observations whose arrays agree in shape, subtask ends
inside the episode; the first problem as one line naming the step and what was expected."""

from __future__ import annotations

from typing import Any

import numpy as np

from foci_core.types import Demo, Observation


def _finite_poses(what: str, pose: Any, steps: int | None) -> str | None:
    matrix = np.asarray(getattr(pose, "matrix", pose))
    if matrix.dtype.kind not in "fiu":
        return f"{what} holds {matrix.dtype} values, expected numbers"
    if steps is not None and matrix.shape != (steps, 4, 4):
        return f"{what} has shape {matrix.shape}, expected ({steps}, 4, 4): one pose per step"
    if not np.isfinite(matrix).all():
        return f"{what} holds NaN or infinite values, expected finite poses"
    return None


def _observation_problem(step: int, obs: Observation) -> str | None:
    where = f"observation {step}"
    for name, cloud in obs.clouds.items():
        cloud = np.asarray(cloud)
        if cloud.ndim != 2 or cloud.shape[1] != 3:
            return f"{where}: cloud '{name}' has shape {cloud.shape}, expected (N, 3) points"
        if not np.isfinite(cloud).all():
            return f"{where}: cloud '{name}' holds NaN or infinite points"
        if obs.colors is not None and name in obs.colors and np.asarray(obs.colors[name]).shape != cloud.shape:
            return (
                f"{where}: colours of '{name}' have shape {np.asarray(obs.colors[name]).shape}, expected {cloud.shape}"
            )
    if obs.robot_cloud is not None:
        robot = np.asarray(obs.robot_cloud)
        if robot.ndim != 2 or robot.shape[1] != 3 or not np.isfinite(robot).all():
            return f"{where}: the robot's cloud has shape {robot.shape} or non-finite points, expected finite (N, 3)"
    for what, pose in [("tcp_pose", obs.tcp_pose), *((f"object pose '{n}'", p) for n, p in obs.object_poses.items())]:
        problem = _finite_poses(f"{where}: {what}", pose, None)
        if problem or np.asarray(pose.matrix).shape != (4, 4):
            return problem or f"{where}: {what} has shape {np.asarray(pose.matrix).shape}, expected (4, 4)"
    if obs.camera is not None:
        intrinsics = np.asarray(obs.camera.intrinsics)
        if intrinsics.shape != (3, 3) or not np.isfinite(intrinsics).all():
            return f"{where}: camera intrinsics of shape {intrinsics.shape}, expected a finite 3 x 3 matrix"
        problem = _finite_poses(f"{where}: camera extrinsics", obs.camera.extrinsics, None)
        if problem:
            return problem
        if obs.camera.width <= 0 or obs.camera.height <= 0:
            return f"{where}: camera size {obs.camera.width} x {obs.camera.height}, expected positive"
    return None


def demo_problem(demo: Demo) -> str | None:
    """What makes a demo read from a file unusable, in a phrase (None: nothing): every array's
    shape against the demo's length, poses and points finite, subtask ends in order within the
    demo, observations at steps of the demo. Checked once here, so that no part meets a
    damaged demo (its fault would be blamed on the part)."""
    steps = demo.length
    if steps < 1:
        return "it has no steps"
    problem = _finite_poses("tcp_poses", demo.tcp_poses, steps)
    if problem:
        return problem
    for name, pose in demo.object_poses.items():
        problem = _finite_poses(f"the poses of object '{name}'", pose, steps)
        if problem:
            return problem
    if np.asarray(demo.gripper_closed).shape != (steps,):
        return f"gripper_closed has shape {np.asarray(demo.gripper_closed).shape}, expected ({steps},)"
    qpos = np.asarray(demo.qpos)
    if qpos.ndim != 2 or qpos.shape[0] != steps or qpos.dtype.kind not in "fiu" or not np.isfinite(qpos).all():
        return f"qpos has shape {qpos.shape} (or non-finite values), expected finite ({steps}, joints)"
    if demo.actions is not None:
        actions = np.asarray(demo.actions)
        if actions.size and (actions.ndim != 2 or actions.dtype.kind not in "fiu" or not np.isfinite(actions).all()):
            return f"actions have shape {actions.shape} (or non-finite values), expected finite (steps - 1, A)"
    ends = list(demo.subtask_ends)
    if any(not 0 <= t < steps for t in ends):
        return f"subtask_ends {ends} run outside the demo's steps 0..{steps - 1}"
    if any(b < a for a, b in zip(ends, ends[1:])):
        return f"subtask_ends {ends} are not in order"
    if not isinstance(demo.meta, dict):
        return f"meta is {type(demo.meta).__name__}, expected a JSON object"
    for name, mesh in demo.meshes.items():
        vertices, faces = np.asarray(mesh.vertices), np.asarray(mesh.faces)
        if vertices.ndim != 2 or vertices.shape[1:] != (3,) or not np.isfinite(vertices).all():
            return (
                f"the mesh of '{name}' has vertices of shape {vertices.shape} (or non-finite), expected finite (N, 3)"
            )
        if faces.size and (
            faces.ndim != 2
            or faces.shape[1] != 3
            or faces.dtype.kind not in "iu"
            or faces.min() < 0
            or faces.max() >= len(vertices)
        ):
            return (
                f"the mesh of '{name}' has faces of shape {faces.shape} naming vertices outside 0.."
                f"{len(vertices) - 1}, expected (M, 3) vertex indices"
            )
    for step, obs in sorted(demo.observations.items()):
        if not 0 <= step < steps:
            return f"observation {step} lies outside the demo's steps 0..{steps - 1}"
        problem = _observation_problem(step, obs)
        if problem:
            return problem
    return None
