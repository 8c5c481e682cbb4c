"""Object poses along a whole demo from the few frames where they were estimated.

A demo stores observations only at some steps (its first frame and each subtask start), and a
single-view estimate may be missing or noisy. Following the paper's appendix, objects are taken
to be rigid and the grasp rigid:

- while the gripper holds an object (from the end of the subtask that closes on it to the end of
  the next subtask that opens), its pose is the TCP pose composed with one fixed grasp offset
  `T_ofs = T_tcp^-1 T_obj`, averaged over the estimates during the grasp that agree with the
  last pose before it (or, with none, taken from that pose). This fills the gaps and removes per-frame drift;
- otherwise the object is at rest: each frame takes the latest known pose (observed, or where the
  gripper left it), and frames before the first estimate take that first estimate;
- an object that no subtask moves (never a source, never grasped, never pushed: a target at rest,
  a cabinet) has one pose for the whole demo, from its estimates that agree (`still_track`).

For a symmetric object every estimate is first turned into the symmetric equivalent nearest the
previous known pose, so that the object's frame does not jump between equivalent choices.

    tracks = demo_tracks(demo, task, estimator, meshes)
    tracks["peg"].poses  # Pose (T,)
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from foci_core.errors import FociError
from foci_core.geometry.se3 import Pose
from foci_core.geometry.symmetry import equivalent_nearest, get_symmetry
from foci_core.parts.interfaces import PoseEstimator
from foci_core.perception.markers import marker_estimate
from foci_core.types import GRIPPER, Demo, InteractionKind, Mesh, PoseEstimate, TaskSpec

OBSERVED, CARRIED, AT_REST = "observed", "carried", "at-rest"


@dataclass
class PoseTrack:
    """One object's pose at every step of a demo, and where each came from."""

    name: str
    poses: Pose  # (T,)
    origin: np.ndarray  # (T,) str: "observed", "carried" (with the gripper) or "at-rest" (held over)
    confidence: np.ndarray  # (T,) the confidence of the estimate(s) each pose rests on
    grasp_offset: list[Pose]  # T_tcp^-1 T_obj of each grasp, in order

    def __len__(self) -> int:
        return len(self.poses)


def grasp_intervals(task: TaskSpec, demo: Demo) -> dict[str, list[tuple[int, int]]]:
    """Steps [t_close, t_open] during which each object is held, from the task's gripper events:
    a GOI subtask ending in "close" grasps its target; the next subtask ending in "open" (or the
    demo's end) releases it."""
    if len(demo.subtask_ends) != len(task.subtasks):
        raise FociError(
            f"demo of '{demo.task}' (seed {demo.seed}) has {len(demo.subtask_ends)} subtask ends "
            f"but task '{task.name}' has {len(task.subtasks)} subtasks"
        )
    out: dict[str, list[tuple[int, int]]] = {}
    last = demo.length - 1
    for i, sub in enumerate(task.subtasks):
        if sub.gripper_event != "close" or sub.kind != InteractionKind.GOI:
            continue
        start = int(demo.subtask_ends[i])
        end = last
        for j in range(i + 1, len(task.subtasks)):
            if task.subtasks[j].gripper_event == "open":
                end = int(demo.subtask_ends[j])
                break
        out.setdefault(sub.target, []).append((start, min(end, last)))
    return out


def mean_pose(poses: Sequence[Pose], weights: Sequence[float] | None = None) -> Pose:
    """Weighted mean: translations averaged, rotations by the chordal L2 mean (projected onto
    SO(3) by SVD). Meant for poses that are close to each other."""
    w = np.ones(len(poses)) if weights is None else np.asarray(weights, dtype=np.float64)
    w = w / w.sum()
    mats = np.stack([p.matrix for p in poses])
    u, _, vt = np.linalg.svd(np.einsum("k,kij->ij", w, mats[:, :3, :3]))
    rot = u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt
    return Pose.from_rt(rot, np.einsum("k,ki->i", w, mats[:, :3, 3]))


def track_object(
    name: str,
    length: int,
    estimates: Mapping[int, PoseEstimate],
    tcp_poses: Pose | None = None,
    grasps: Sequence[tuple[int, int]] = (),
    symmetry: str | None = None,
    min_confidence: float = 0.3,
) -> PoseTrack:
    """The pose of `name` at each of `length` steps from `estimates` (step -> estimate), the TCP
    poses (T,) and the steps [t_close, t_open] it is held (see the module's docstring).
    Estimates below `min_confidence` are ignored; with none left, a FociError."""
    sym = get_symmetry(symmetry, where=f"symmetry of '{name}'")
    usable = {int(t): e for t, e in sorted(estimates.items()) if e.confidence >= min_confidence and 0 <= t < length}
    if not usable:
        raise FociError(
            f"no pose estimate of '{name}' with confidence >= {min_confidence} "
            f"(steps tried: {sorted(estimates) or 'none'})"
        )
    if grasps and tcp_poses is None:
        raise ValueError("carrying a grasped object needs the TCP poses")
    hand: Pose = tcp_poses if tcp_poses is not None else Pose.identity((length,))  # read only within grasps
    held = np.zeros(length, dtype=bool)
    for start, end in grasps:
        held[start : end + 1] = True

    poses = np.zeros((length, 4, 4))
    known = np.zeros(length, dtype=bool)
    origin = np.full(length, AT_REST, dtype=object)
    confidence = np.zeros(length)
    offsets: list[Pose] = []

    def folded(pose: Pose, reference: Pose | None) -> Pose:
        if reference is None or sym.is_trivial:
            return pose
        return Pose.from_rt(equivalent_nearest(pose.rotation, reference.rotation, sym), pose.translation)

    previous: Pose | None = None
    grasp_iter = iter(sorted(grasps))
    next_grasp = next(grasp_iter, None)
    t = 0
    current_conf = 0.0
    while t < length:
        if next_grasp is not None and t >= next_grasp[0]:
            start, end = next_grasp
            inside = [(s, e) for s, e in usable.items() if start <= s <= end]
            reference = None if previous is None else hand[start].inv() @ previous
            candidates = [(hand[s].inv() @ e.pose, e.confidence) for s, e in inside]
            if reference is None and candidates:
                reference = candidates[0][0]
            elif candidates:  # a view with the hand over the object can be far off: keep those that agree
                candidates = [(o, c) for o, c in candidates if _agrees(folded(o, reference), reference)]  # type: ignore[arg-type]
            if candidates:
                offset = mean_pose([folded(o, reference) for o, _ in candidates], [c for _, c in candidates])
                conf = float(np.mean([c for _, c in candidates]))
            elif reference is not None:
                offset, conf = reference, current_conf
            else:  # held from the start and never seen: wait for a later estimate
                offset = None
            if offset is not None:
                offsets.append(offset)
                poses[start : end + 1] = (hand[start : end + 1] @ offset).matrix
                known[start : end + 1] = True
                origin[start : end + 1] = CARRIED
                confidence[start : end + 1] = conf
                previous, current_conf = Pose(poses[end]), conf
            next_grasp = next(grasp_iter, None)
            t = end + 1
            continue
        if t in usable and not held[t]:
            pose = folded(usable[t].pose, previous)
            poses[t], known[t], origin[t] = pose.matrix, True, OBSERVED
            previous, current_conf = pose, usable[t].confidence
            confidence[t] = current_conf
        elif previous is not None:
            poses[t], known[t], confidence[t] = previous.matrix, True, current_conf
        t += 1
    if not known.any():
        raise FociError(f"'{name}' is held for the whole demo and never estimated during the grasp")
    first = int(np.argmax(known))
    poses[:first], confidence[:first] = poses[first], confidence[first]  # at rest before the first estimate
    return PoseTrack(name, Pose(poses), origin.astype(str), confidence, offsets)


def _agrees(pose: Pose, reference: Pose, within_m: float = 0.02, within_deg: float = 10.0) -> bool:
    turn = (reference.inv() @ pose).rotation
    angle = np.degrees(np.arccos(np.clip((np.trace(turn) - 1) / 2, -1, 1)))
    return bool(np.linalg.norm(pose.translation - reference.translation) <= within_m and angle <= within_deg)


def still_track(
    name: str,
    length: int,
    estimates: Mapping[int, PoseEstimate],
    symmetry: str | None = None,
    min_confidence: float = 0.3,
    agree_m: float = 0.02,
    agree_deg: float = 10.0,
) -> PoseTrack:
    """The track of an object that no subtask moves (a target at rest, a cabinet, a marker): one
    pose for the whole demo, the confidence-weighted mean of the estimates that agree with the
    most confident one. A view in which the hand hides most of it may get it wrong (a box turned
    by a quarter); taken as "the latest estimate" it would carry that error to the demo's end."""
    sym = get_symmetry(symmetry, where=f"symmetry of '{name}'")
    usable = [(int(t), e) for t, e in sorted(estimates.items()) if e.confidence >= min_confidence and 0 <= t < length]
    if not usable:
        raise FociError(
            f"no pose estimate of '{name}' with confidence >= {min_confidence} "
            f"(steps tried: {sorted(estimates) or 'none'})"
        )
    best = max(usable, key=lambda item: item[1].confidence)[1].pose
    agreeing = []
    for t, e in usable:
        pose = (
            e.pose
            if sym.is_trivial
            else Pose.from_rt(equivalent_nearest(e.pose.rotation, best.rotation, sym), e.pose.translation)
        )
        if _agrees(pose, best, agree_m, agree_deg):
            agreeing.append((t, pose, e.confidence))
    pose = mean_pose([p for _, p, _ in agreeing], [c for _, _, c in agreeing])
    origin = np.full(length, AT_REST, dtype=object)
    origin[[t for t, _, _ in agreeing]] = OBSERVED
    conf = float(np.mean([c for _, _, c in agreeing]))
    return PoseTrack(
        name, Pose(np.repeat(pose.matrix[None], length, axis=0)), origin.astype(str), np.full(length, conf), []
    )


def demo_estimates(
    demo: Demo,
    estimator: PoseEstimator,
    names: Sequence[str],
    meshes: Mapping[str, Mesh] | None = None,
    markers: Sequence[str] = (),
) -> dict[str, dict[int, PoseEstimate]]:
    """`estimator` run on every observation stored in the demo: name -> step -> estimate.
    Markers (no body) are placed at the centre of their points instead."""

    meshes = meshes or {}
    out: dict[str, dict[int, PoseEstimate]] = {name: {} for name in names}
    for step, obs in sorted(demo.observations.items()):
        for name in names:
            if not len(obs.clouds.get(name, ())):  # only where the camera saw it
                continue
            estimate = (
                marker_estimate(obs, name) if name in markers else estimator.estimate(obs, name, meshes.get(name))
            )
            if estimate is not None:
                out[name][int(step)] = estimate
    return out


def demo_tracks(
    demo: Demo,
    task: TaskSpec,
    estimator: PoseEstimator,
    meshes: Mapping[str, Mesh] | None = None,
    names: Sequence[str] | None = None,
    min_confidence: float = 0.3,
) -> dict[str, PoseTrack]:
    """Poses of the task's objects (or `names`) at every step of `demo`, estimated by `estimator`
    on the demo's stored observations and carried with the gripper while grasped."""
    names = list(task.objects if names is None else names)
    estimates = demo_estimates(demo, estimator, names, meshes, task.markers)
    grasps = grasp_intervals(task, demo)
    moved = set(grasps) | {s.source for s in task.subtasks} | {s.moves for s in task.subtasks if s.moves}
    tracks = {
        name: still_track(name, demo.length, estimates[name], task.symmetries.get(name), min_confidence)
        if name not in moved
        else track_object(
            name,
            demo.length,
            estimates[name],
            demo.tcp_poses,
            grasps.get(name, ()),
            task.symmetries.get(name),
            min_confidence,
        )
        for name in names
    }
    for index, sub in enumerate(task.subtasks):
        if sub.moves and sub.moves in tracks and (sub.source in tracks or sub.source == GRIPPER):
            pusher = demo.tcp_poses if sub.source == GRIPPER else tracks[sub.source].poses
            start = int(demo.subtask_ends[index - 1]) + 1 if index > 0 else 0
            carry_pushed(tracks[sub.moves], pusher, start, int(demo.subtask_ends[index]))
    return tracks


def carry_pushed(track: PoseTrack, pusher: Pose, start: int, end: int) -> PoseTrack:
    """Fill in the motion of an object that `pusher` moved between `start` and `end` without
    holding it (a cube pulled by a tool), from its pose at rest before and the first estimate
    after: while moving it keeps the offset to the pusher that it has at that estimate, and the
    contact began where that offset puts it nearest its pose at rest. In place; returns it."""
    after = [t for t in range(end, len(track)) if track.origin[t] == OBSERVED]
    if not after or start >= end:
        return track  # never seen after the push: it stays where it was seen
    seen = after[0]
    offset = pusher[seen].inv() @ track.poses[seen]  # the source-to-object contact offset
    carried = pusher[start : seen + 1] @ offset
    rest = track.poses[start].translation
    contact = start + int(np.argmin(np.linalg.norm(carried.translation - rest, axis=1)))
    mats = track.poses.matrix.copy()
    mats[contact : seen + 1] = carried.matrix[contact - start :]
    origin = track.origin.copy()
    origin[contact : seen + 1] = CARRIED
    track.poses, track.origin = Pose(mats), origin
    return track
