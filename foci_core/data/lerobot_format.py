"""Foci demo files as LeRobot datasets (LeRobot's codebase v3.0 layout), written and read back
with pyarrow/pandas, without importing `lerobot`.

    meta/info.json      codebase_version "v3.0", fps, features (dtype, shape, names), counts, paths
    meta/stats.json     min/max/mean/std/count per feature (images per channel, in [0, 1])
    meta/tasks.parquet  index: the task text, column task_index
    meta/episodes/chunk-000/file-000.parquet   one row per episode: its rows and its video span
    data/chunk-000/file-000.parquet            one row per controller step
    videos/observation.images.front/chunk-000/file-000.mp4   every episode, one after another
    meta/foci/demos.h5  the Foci demo file itself (key-frame observations, object models, camera
                        calibration, simulator states): what LeRobot's columns cannot carry

A demo holds the camera's picture at its key frames only (the first frame and each subtask's
start); the video shows at each step the last key frame's picture, and `observation.image_step`
says which step that picture is from. Depth (`observation.depth`, millimetres, 0 = no depth) is
held the same way.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from foci_core.data.demofile import DemoFile
from foci_core.errors import DataFileError
from foci_core.types import Demo, Observation

CODEBASE_VERSION = "v3.0"
IMAGE_KEY = "observation.images.front"
DEPTH_KEY = "observation.depth"
FOCI_SIDECAR = "meta/foci/demos.h5"
DATA_FILE = "data/chunk-000/file-000.parquet"
EPISODES_FILE = "meta/episodes/chunk-000/file-000.parquet"
VIDEO_FILE = f"videos/{IMAGE_KEY}/chunk-000/file-000.mp4"
_INDEX_FEATURES = {
    name: {"dtype": "int64", "shape": [1], "names": None}
    for name in ("frame_index", "episode_index", "index", "task_index")
}


def state_names(dof: int) -> list[str]:
    return (
        [f"joint_{j}" for j in range(dof)]
        + ["tcp_x", "tcp_y", "tcp_z", "tcp_qw", "tcp_qx", "tcp_qy", "tcp_qz"]
        + ["gripper_closed"]
    )


def demo_state(demo: Demo) -> np.ndarray:
    """(T, dof + 8): joint positions, TCP position and quaternion (w, x, y, z), gripper closed (0/1)."""
    return np.concatenate(
        [
            np.asarray(demo.qpos, np.float64),
            demo.tcp_poses.pos_quat("wxyz"),
            np.asarray(demo.gripper_closed, np.float64)[:, None],
        ],
        1,
    ).astype(np.float32)


def demo_actions(demo: Demo) -> np.ndarray:
    """(T, A): the controller's actions; the last step, which no action follows, repeats the last one."""
    actions = np.asarray(demo.actions, np.float32)
    if len(actions) != demo.length - 1 or actions.ndim != 2 or actions.shape[1] == 0:
        raise DataFileError(
            f"demo of seed {demo.seed}: {actions.shape} actions for {demo.length} steps; "
            "a LeRobot export needs one controller action per step (record the demos again)"
        )
    return np.concatenate([actions, actions[-1:]], 0)


def key_frame_picture(obs: Observation) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 3) uint8 colour and (H, W) uint16 depth in mm of one observation's camera frame:
    each pixel with a valid depth gets its point's colour and camera-frame z; the others 0."""
    frame, camera = obs.frame, obs.camera
    if frame is None or camera is None or frame.colors is None:
        raise DataFileError(
            f"observation at step {obs.step} has no coloured camera frame; a LeRobot export needs "
            "demos recorded with frames (demo format version 2: `foci demos collect`)"
        )
    rgb = np.zeros((camera.height, camera.width, 3), np.uint8)
    depth = np.zeros((camera.height, camera.width), np.uint16)
    rows, cols = frame.pixels[:, 0], frame.pixels[:, 1]
    rgb[rows, cols] = frame.colors
    z = camera.extrinsics.inv().apply(np.asarray(frame.points, np.float64))[:, 2]
    depth[rows, cols] = np.clip(np.round(z * 1000.0), 0, np.iinfo(np.uint16).max).astype(np.uint16)
    return rgb, depth


def held_pictures(demo: Demo) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per step: the step of the last key frame at or before it, its colour image and its depth."""
    steps = sorted(demo.observations)
    if not steps or steps[0] != 0:
        raise DataFileError(f"demo of seed {demo.seed}: no observation at step 0 (key frames at {steps})")
    pictures = {s: key_frame_picture(demo.observations[s]) for s in steps}
    source = np.asarray(steps)[np.searchsorted(steps, np.arange(demo.length), side="right") - 1]
    return source, np.stack([pictures[s][0] for s in source]), np.stack([pictures[s][1] for s in source])


def _stats(values: np.ndarray, keep: tuple[int, ...] = ()) -> dict[str, list]:
    axes = tuple(a for a in range(values.ndim) if a not in keep)
    v = values.astype(np.float64)
    return {
        "min": np.min(v, axis=axes).tolist(),
        "max": np.max(v, axis=axes).tolist(),
        "mean": np.mean(v, axis=axes).tolist(),
        "std": np.std(v, axis=axes).tolist(),
        "count": [len(values)],
    }


def _image_stats(images: np.ndarray) -> dict[str, list]:
    """Per channel, in [0, 1], shaped (3, 1, 1) as LeRobot keeps image statistics."""
    s = _stats(images / 255.0, keep=(3,))
    return {k: (v if k == "count" else [[[c]] for c in v]) for k, v in s.items()}


def _write_video(path: Path, frames: np.ndarray, fps: int) -> None:
    import imageio.v2 as imageio

    path.parent.mkdir(parents=True, exist_ok=True)
    # every frame a key frame (-g 1): a reader seeking to any timestamp decodes it alone
    with imageio.get_writer(
        path,
        fps=fps,
        codec="libx264",
        pixelformat="yuv420p",
        macro_block_size=1,
        ffmpeg_params=["-g", "1", "-crf", "18"],
        ffmpeg_log_level="error",
    ) as writer:
        for frame in frames:
            writer.append_data(frame)


def export_lerobot(
    demo_path: str | Path, out: str | Path, *, instruction: str, fps: int | None = None
) -> dict[str, Any]:
    """Write the demos of `demo_path` as a LeRobot dataset in the folder `out`; return its info."""
    import pandas as pd
    import pyarrow as pa
    import pyarrow.parquet as pq

    out = Path(out)
    with DemoFile(demo_path) as f:
        demos = f.demos()
        attrs = dict(f.attrs)
    if not demos:
        raise DataFileError(f"{demo_path}: no demos to export")
    fps = int(fps or demos[0].meta.get("control_freq") or 0)
    if fps <= 0:
        raise DataFileError(f"{demo_path}: the demos name no control_freq; give --fps")
    columns: dict[str, list] = {
        k: []
        for k in (
            "observation.state",
            "action",
            DEPTH_KEY,
            "observation.image_step",
            "timestamp",
            "frame_index",
            "episode_index",
            "index",
            "task_index",
        )
    }
    frames, episodes, total = [], [], 0
    for i, demo in enumerate(demos):
        state, actions = demo_state(demo), demo_actions(demo)
        source, rgb, depth = held_pictures(demo)
        n = demo.length
        columns["observation.state"] += list(state)
        columns["action"] += list(actions)
        columns[DEPTH_KEY] += [d.reshape(-1) for d in depth]
        columns["observation.image_step"] += [int(s) for s in source]
        columns["timestamp"] += [np.float32(t / fps) for t in range(n)]
        columns["frame_index"] += list(range(n))
        columns["episode_index"] += [i] * n
        columns["index"] += list(range(total, total + n))
        columns["task_index"] += [0] * n
        frames.append(rgb)
        start = total / fps
        episodes.append(
            {
                "episode_index": i,
                "tasks": [instruction],
                "length": n,
                "data/chunk_index": 0,
                "data/file_index": 0,
                "dataset_from_index": total,
                "dataset_to_index": total + n,
                f"videos/{IMAGE_KEY}/chunk_index": 0,
                f"videos/{IMAGE_KEY}/file_index": 0,
                f"videos/{IMAGE_KEY}/from_timestamp": start,
                f"videos/{IMAGE_KEY}/to_timestamp": (total + n) / fps,
                "meta/episodes/chunk_index": 0,
                "meta/episodes/file_index": 0,
            }
        )
        total += n
    images = np.concatenate(frames, 0)
    height, width = images.shape[1:3]
    dof, act = demos[0].qpos.shape[1], columns["action"][0].shape[0]
    features = {
        IMAGE_KEY: {
            "dtype": "video",
            "shape": [height, width, 3],
            "names": ["height", "width", "channels"],
            "info": {
                "video.height": height,
                "video.width": width,
                "video.codec": "h264",
                "video.pix_fmt": "yuv420p",
                "video.is_depth_map": False,
                "video.fps": fps,
                "video.channels": 3,
                "has_audio": False,
            },
        },
        "observation.state": {"dtype": "float32", "shape": [dof + 8], "names": state_names(dof)},
        "action": {
            "dtype": "float32",
            "shape": [act],
            "names": [f"joint_{j}_target" for j in range(act - 1)] + ["gripper"],
        },
        # row-major (height, width) in millimetres, flat: a list column every LeRobot version reads
        DEPTH_KEY: {"dtype": "uint16", "shape": [height * width], "names": [f"depth_mm_{height}x{width}"]},
        "observation.image_step": {"dtype": "int64", "shape": [1], "names": None},
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
        **_INDEX_FEATURES,
    }
    if out.exists() and any(out.iterdir()):
        raise DataFileError(f"{out}: not empty; a LeRobot export writes a new folder")
    table = pa.table(
        {
            "observation.state": pa.array(
                [list(map(float, r)) for r in columns["observation.state"]], pa.list_(pa.float32(), dof + 8)
            ),
            "action": pa.array([list(map(float, r)) for r in columns["action"]], pa.list_(pa.float32(), act)),
            DEPTH_KEY: pa.FixedSizeListArray.from_arrays(
                pa.array(np.concatenate(columns[DEPTH_KEY]), pa.uint16()), height * width
            ),
            # a shape (1,) feature is a plain column to LeRobot, like the index columns
            "observation.image_step": pa.array(columns["observation.image_step"], pa.int64()),
            "timestamp": pa.array(columns["timestamp"], pa.float32()),
            **{k: pa.array(columns[k], pa.int64()) for k in ("frame_index", "episode_index", "index", "task_index")},
        }
    )
    for rel in (DATA_FILE, EPISODES_FILE, VIDEO_FILE, FOCI_SIDECAR):
        (out / rel).parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, out / DATA_FILE, compression="zstd")
    pd.DataFrame(episodes).to_parquet(out / EPISODES_FILE)
    pd.DataFrame({"task_index": [0]}, index=pd.Index([instruction], name="task")).to_parquet(out / "meta/tasks.parquet")
    _write_video(out / VIDEO_FILE, images, fps)
    shutil.copyfile(demo_path, out / FOCI_SIDECAR)
    if Path(demo_path).with_suffix(".json").is_file():  # the ManiSkill-style sidecar, for an exact round trip
        shutil.copyfile(Path(demo_path).with_suffix(".json"), (out / FOCI_SIDECAR).with_suffix(".json"))
    stats = {
        "observation.state": _stats(np.stack(columns["observation.state"])),
        "action": _stats(np.stack(columns["action"])),
        IMAGE_KEY: _image_stats(images),
        DEPTH_KEY: _stats(np.stack(columns[DEPTH_KEY]).reshape(-1, 1)),
        "observation.image_step": _stats(np.asarray(columns["observation.image_step"])[:, None]),
    }
    for key in ("timestamp", "frame_index", "episode_index", "index", "task_index"):
        stats[key] = _stats(np.asarray(columns[key], np.float64)[:, None])
    (out / "meta/stats.json").write_text(json.dumps(stats, indent=1))
    info = {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": str(attrs.get("robot", "panda")),
        "total_episodes": len(demos),
        "total_frames": total,
        "total_tasks": 1,
        "chunks_size": 1000,
        "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 200,
        "fps": fps,
        "splits": {"train": f"0:{len(demos)}"},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
        "features": features,
    }
    (out / "meta/info.json").write_text(json.dumps(info, indent=2))
    return info


def foreign_gaps(root: Path, info: dict[str, Any]) -> list[str]:
    """What a LeRobot dataset lacks that a Foci demo needs."""
    features = info.get("features", {})
    gaps = []
    if not any("depth" in k for k in features):
        gaps.append("depth (a depth feature)")
    if not (root / FOCI_SIDECAR).is_file():
        gaps += [
            "camera pose and intrinsics",
            "object models (meshes)",
            "object poses per step and key-frame observations (meta/foci/demos.h5)",
        ]
    return gaps


def import_lerobot(root: str | Path) -> tuple[Path, list[Demo]]:
    """The Foci demos of a LeRobot dataset Foci exported, checked against its parquet columns;
    a dataset from elsewhere is refused in one line naming what it lacks."""
    import pyarrow.parquet as pq

    root = Path(root)
    info_path = root / "meta/info.json"
    try:
        info = json.loads(info_path.read_text())
    except (OSError, ValueError) as exc:
        raise DataFileError(f"{info_path}: not a LeRobot dataset's info ({exc})") from None
    if info.get("codebase_version") != CODEBASE_VERSION:
        raise DataFileError(
            f"{info_path}: codebase_version {info.get('codebase_version')!r}; "
            f"Foci reads LeRobot's {CODEBASE_VERSION} datasets"
        )
    gaps = foreign_gaps(root, info)
    if gaps:
        raise DataFileError(f"{root}: this LeRobot dataset lacks what Foci's demos need: {', '.join(gaps)}")
    sidecar = root / FOCI_SIDECAR
    with DemoFile(sidecar) as f:
        demos = f.demos()
    table = pq.read_table(root / DATA_FILE, columns=["episode_index", "observation.state", "action"])
    episode = np.asarray(table["episode_index"])
    state = np.asarray(table["observation.state"].to_pylist(), np.float32)
    action = np.asarray(table["action"].to_pylist(), np.float32)
    for i, demo in enumerate(demos):
        rows = episode == i
        if not (np.array_equal(state[rows], demo_state(demo)) and np.array_equal(action[rows], demo_actions(demo))):
            raise DataFileError(
                f"{root / DATA_FILE}: episode {i}'s state or action columns differ from "
                f"{sidecar}: the dataset was edited after export"
            )
    if len(demos) != len(np.unique(episode)):
        raise DataFileError(f"{root / DATA_FILE}: {len(np.unique(episode))} episodes, {sidecar}: {len(demos)} demos")
    return sidecar, demos
