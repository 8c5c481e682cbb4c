"""Closed loop: a subtask's target and the held object seen again, and how the waypoints still
to come change where one of them moved (`execution.closed_loop`)."""

from __future__ import annotations

import numpy as np

from foci_core.geometry.se3 import Pose, rotation_angle
from foci_core.geometry.symmetry import equivalent_nearest
from foci_core.types import GRIPPER, Observation

from .episode import EpisodeState
from .outcomes import Correction
from .samples import SampleBuilder
from .shape_twins import twin_nearest
from .subtask_rules import held_object


def reground(
    episode: EpisodeState,
    builder: SampleBuilder,
    observation: Observation,
    clouds: dict,
    index: int,
    carry: bool = False,
    force: bool = False,
) -> Correction | None:
    """Closed loop: subtask `index`'s target and the held object seen again in `observation`.
    One that moved (beyond `execution.feedback`'s tolerance) takes its new pose, the held one
    a new grasp offset. Returns how the segment's TCP waypoints change with them, or None
    where nothing moved (`force`: the new estimates are taken all the same). `carry`: waypoints already
    predicted are carried into the new
    frames (mid-segment), so the new pose is taken as the one of its symmetric look-alikes
    nearest the old (a cube seen a quarter turn on has not turned)."""
    task, executor = episode.task, episode.executor
    subtask = task.subtasks[index]
    held = held_object(task, index)
    left, right, changed = Pose(), Pose(), False
    for name in dict.fromkeys((subtask.target, held)):
        if name is None or name == GRIPPER or name in task.markers:
            continue
        seen = builder.object_cloud(observation, name, episode.mesh(name))
        if seen is None:
            continue
        cloud, pose = seen
        tcp = executor.canonical_tcp()
        in_hand = name == held and episode.grasp_offset is not None
        believed = tcp @ episode.grasp_offset.inv() if in_hand else episode.estimates.get(name)
        if in_hand and believed is not None:
            # a grip keeps an object's ends where they were: of the poses its shape cannot tell
            # apart (a peg's ends, told by colours the fingers may hide), the one nearest the belief
            pose = twin_nearest(pose, believed, episode.mesh(name))
            pose = Pose.from_rt(
                equivalent_nearest(pose.rotation, believed.rotation, task.symmetries.get(name)), pose.translation
            )
            pivoted = as_the_grip_allows(tcp, believed, pose, episode.settings.feedback, long_axis(episode.mesh(name)))
            if pivoted is None:
                # the fingers hide much of a held object: a fit that tips it out of the grip,
                # slides it through the fingers or swings it round is the estimate's error
                episode.info["regrounds_refused"] = episode.info.get("regrounds_refused", 0) + 1
                continue
            pose = pivoted
        moved = None if believed is None else episode.moved(name, believed, pose)
        if believed is not None and moved is None and not force:
            continue  # where the robot believed it: keep the estimate made with the better view
        if carry and believed is not None:
            pose = Pose.from_rt(
                equivalent_nearest(pose.rotation, believed.rotation, task.symmetries.get(name)), pose.translation
            )
            cloud = builder.cloud_in(observation, name, pose)
        # a rigid object's points in its own frame do not change as it moves: the first view's,
        # which the arm hid least, stay (the fingers hide much of a held one now)
        clouds.setdefault(name, cloud)
        episode.believe(name, pose, observation)
        if in_hand:
            offset = pose.inv() @ tcp
            right = right @ episode.grasp_offset.inv() @ offset
            episode.grasp_offset = offset
        elif believed is not None and name == subtask.target:
            left = pose @ believed.inv() @ left
        changed = True
        episode.info.setdefault("regrounded", []).append(
            {
                "subtask": index,
                "object": name,
                "step": observation.step,
                **({"moved_m": round(moved[0], 4), "turned_deg": round(moved[1], 2)} if moved else {}),
            }
        )
    if not changed:
        return None
    return Correction(left, right, episode.scene(index, subtask))


def long_axis(mesh) -> np.ndarray | None:
    """The unit axis of the object's frame along which its model is longest, where it is at
    least half as long again as across (a peg); None for a squat one (a cube)."""
    if mesh is None:
        return None
    extent = np.ptp(np.asarray(mesh.vertices, float), axis=0)
    order = np.argsort(extent)
    if extent[order[2]] < 1.5 * extent[order[1]]:
        return None
    return np.eye(3)[order[2]]


def as_the_grip_allows(tcp: Pose, believed: Pose, seen: Pose, feedback, axis: np.ndarray | None = None) -> Pose | None:
    """The held object's pose `seen` again, as a parallel grip lets it move from `believed`
    (world poses, the hand at `tcp`): a pivot about the fingers' closing axis through the TCP
    (the canonical TCP's y), as an object slips between the pads. The estimate's turn about that
    axis is kept and the rest dropped; None where the rest is more than a small error
    (`feedback.grasp_tilt_deg` off the axis, `feedback.grasp_shift_m` of the grasp point) or the
    turn is over `feedback.grasp_turn_deg`. Along a long object's `axis` (its own frame) the
    shift may be up to `feedback.grasp_slide_m`: the fingers hide its middle, and a prism's
    visible ends leave its place along its length open, where its turn is still clear."""
    was, now = tcp.inv() @ believed, tcp.inv() @ seen  # in the hand's frame
    turn = now.rotation @ was.rotation.T
    angle = float(np.arctan2(turn[0, 2] - turn[2, 0], turn[0, 0] + turn[2, 2]))  # the twist about y
    c, s = np.cos(angle), np.sin(angle)
    pivot = Pose.from_rt(np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]), np.zeros(3))
    grip = pivot @ was  # the object pivoted about the TCP's closing axis by the estimate's turn
    tilt = float(np.degrees(rotation_angle(now.rotation @ grip.rotation.T)))
    if abs(np.degrees(angle)) > feedback.grasp_turn_deg or tilt > feedback.grasp_tilt_deg:
        return None
    shift = now.translation - grip.translation
    along = 0.0
    if axis is not None:
        length = grip.rotation @ np.asarray(axis, float)  # the object's length, in the hand's frame
        along = float(shift @ length)
        shift = shift - along * length
    if float(np.linalg.norm(shift)) > feedback.grasp_shift_m or abs(along) > feedback.grasp_slide_m:
        return None
    return tcp @ grip
