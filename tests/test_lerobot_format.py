"""`foci demos export --format lerobot` / `foci demos import`: LeRobot's v3.0 layout, written
without lerobot; loaded through lerobot itself where FOCI_LEROBOT_PYTHON names a Python with it."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from foci_core.data.demo_digest import compare_files
from foci_core.data.demofile import write_demos
from foci_core.data.lerobot_format import (
    DATA_FILE,
    EPISODES_FILE,
    VIDEO_FILE,
    export_lerobot,
    key_frame_picture,
)
from foci_core.geometry.se3 import Pose
from foci_core.types import CameraFrame, CameraInfo, Demo, Mesh, Observation

H, W, FPS = 48, 64, 20
ENV = {"env_id": "StackCube-v1", "task": "stack-cube", "robot": "panda", "control_mode": "pd_joint_pos"}


def _frame(rng, camera: CameraInfo, shift: int) -> tuple[CameraFrame, np.ndarray, np.ndarray]:
    """A camera frame back-projected from a known depth image and a smooth colour image."""
    rows, cols = np.mgrid[0:H, 0:W]
    depth = 0.6 + 0.4 * rows / H + 0.05 * np.sin(cols / 7.0 + shift)
    valid = rng.random((H, W)) > 0.2  # pixels without depth stay black
    rgb = np.stack([rows * 255 // H, cols * 255 // W, np.full((H, W), 40 + 60 * shift)], -1).astype(np.uint8)
    pix = np.stack([rows[valid], cols[valid]], 1).astype(np.int32)
    k = camera.intrinsics
    z = depth[valid]
    cam_pts = np.stack([(pix[:, 1] - k[0, 2]) * z / k[0, 0], (pix[:, 0] - k[1, 2]) * z / k[1, 1], z], 1)
    frame = CameraFrame(points=camera.extrinsics.apply(cam_pts), colors=rgb[valid], pixels=pix, info=camera)
    return frame, np.where(valid[..., None], rgb, 0), np.where(valid, np.round(depth * 1000), 0).astype(np.uint16)


def _demo(seed: int) -> tuple[Demo, dict]:
    rng = np.random.default_rng(seed)
    steps = 12 + seed
    tcp = Pose.from_pos_quat(rng.normal(size=(steps, 3)), np.tile([1.0, 0, 0, 0], (steps, 1)), order="wxyz")
    cube = Pose.from_pos_quat(rng.normal(size=(steps, 3)), np.tile([1.0, 0, 0, 0], (steps, 1)), order="wxyz")
    camera = CameraInfo(
        np.array([[60.0, 0, W / 2], [0, 60, H / 2], [0, 0, 1]]),
        Pose.from_pos_quat(np.array([0.5, 0, 0.6]), np.array([0.0, 1, 0, 0]), order="wxyz"),
        W,
        H,
    )
    truth, obs = {}, {}
    for t in (0, 5):
        frame, rgb, depth = _frame(rng, camera, t)
        truth[t] = (rgb, depth)
        obs[t] = Observation(
            step=t,
            clouds={"cube": frame.points[:10]},
            camera=camera,
            tcp_pose=tcp[t],
            gripper_closed=t >= 5,
            qpos=rng.normal(size=7),
            object_poses={"cube": cube[t]},
            frame=frame,
        )
    demo = Demo(
        task="stack-cube",
        seed=seed,
        tcp_poses=tcp,
        gripper_closed=np.arange(steps) >= 5,
        qpos=rng.normal(size=(steps, 7)),
        object_poses={"cube": cube},
        subtask_ends=[5, steps - 1],
        observations=obs,
        success=True,
        meta={"control_freq": FPS},
        meshes={"cube": Mesh(rng.normal(size=(8, 3)), rng.integers(0, 8, size=(12, 3)))},
        actions=rng.normal(size=(steps - 1, 8)).astype(np.float32),
    )
    return demo, truth


def _file(tmp_path: Path) -> tuple[Path, list]:
    pairs = [_demo(0), _demo(1)]
    path = tmp_path / "demos.h5"
    write_demos(path, [d for d, _ in pairs], env_info=ENV, versions={})
    return path, pairs


def test_key_frame_picture_gives_back_the_colour_and_depth_the_camera_saw():
    demo, truth = _demo(0)
    for step, (rgb, depth) in truth.items():
        got_rgb, got_depth = key_frame_picture(demo.observations[step])
        assert np.array_equal(got_rgb, rgb)
        assert np.abs(got_depth.astype(int) - depth).max() <= 1  # mm, rounding of float32-free maths


def test_export_writes_lerobots_layout_and_import_gives_the_demos_back(tmp_path):
    import imageio.v3 as iio
    import pyarrow as pa
    import pyarrow.parquet as pq

    from foci_cli.app import app

    path, pairs = _file(tmp_path)
    out = tmp_path / "ds"
    result = CliRunner().invoke(app, ["demos", "export", str(path), "--format", "lerobot", "--out", str(out)])
    assert result.exit_code == 0, result.output
    info = json.loads((out / "meta/info.json").read_text())
    lengths = [d.length for d, _ in pairs]
    assert info["codebase_version"] == "v3.0" and info["fps"] == FPS
    assert info["total_episodes"] == 2 and info["total_frames"] == sum(lengths)
    features = info["features"]
    assert features["observation.state"]["shape"] == [7 + 8] and features["action"]["shape"] == [8]
    assert features["observation.images.front"]["dtype"] == "video"
    assert features["observation.images.front"]["shape"] == [H, W, 3]
    data = pq.read_table(out / DATA_FILE)
    for key, ft in features.items():
        if ft["dtype"] == "video":
            continue
        column = data[key]
        assert len(column) == sum(lengths)
        width = ft["shape"][0]
        if ft["shape"] == [1]:  # LeRobot reads these as plain columns
            assert column.type == pa.from_numpy_dtype(np.dtype(ft["dtype"]))
        else:
            assert column.type.list_size == width
            assert column.type.value_type == pa.from_numpy_dtype(np.dtype(ft["dtype"]))
    assert np.asarray(data["index"]).tolist() == list(range(sum(lengths)))
    episodes = pq.read_table(out / EPISODES_FILE).to_pylist()
    assert [e["length"] for e in episodes] == lengths
    assert episodes[1]["dataset_from_index"] == lengths[0]
    assert episodes[1]["videos/observation.images.front/from_timestamp"] == pytest.approx(lengths[0] / FPS)
    tasks = pq.read_table(out / "meta/tasks.parquet").to_pandas()
    assert tasks.loc[episodes[0]["tasks"][0]].task_index == 0
    stats = json.loads((out / "meta/stats.json").read_text())
    assert np.asarray(stats["observation.images.front"]["mean"]).shape == (3, 1, 1)
    video = iio.imread(out / VIDEO_FILE)
    assert video.shape == (sum(lengths), H, W, 3)
    # the frames between key frames hold the last key frame's picture (steps 0-4: 0, then 5)
    shown = video[lengths[0] + 7].astype(int)
    right, wrong = (np.abs(shown - pairs[1][1][step][0]).mean() for step in (5, 0))
    assert right < 12 and right < wrong / 2, (right, wrong)  # h264 and 4:2:0 colour blur the holes
    assert data["observation.image_step"].to_pylist()[lengths[0] :][:7] == [0] * 5 + [5] * 2
    depth = np.asarray(data["observation.depth"][lengths[0] + 7].as_py(), np.uint16).reshape(H, W)
    assert np.array_equal(depth, key_frame_picture(pairs[1][0].observations[5])[1])

    back = tmp_path / "back.h5"
    result = CliRunner().invoke(app, ["demos", "import", str(out), "--out", str(back)])
    assert result.exit_code == 0, result.output
    assert compare_files(path, back) == []


def test_import_names_what_a_foreign_or_edited_dataset_lacks(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    from foci_cli.app import app

    path, _ = _file(tmp_path)
    out = tmp_path / "ds"
    export_lerobot(path, out, instruction="stack the red cube on the green one")
    (out / "meta/foci/demos.h5").unlink()
    info = json.loads((out / "meta/info.json").read_text())
    del info["features"]["observation.depth"]
    (out / "meta/info.json").write_text(json.dumps(info))
    result = CliRunner().invoke(app, ["demos", "import", str(out), "--out", str(tmp_path / "x.h5")])
    assert result.exit_code != 0
    line = result.output.strip()
    assert "\n" not in line and "Traceback" not in line
    assert "depth" in line and "camera pose and intrinsics" in line and "object models" in line

    edited = tmp_path / "ds2"
    export_lerobot(path, edited, instruction="stack")
    table = pq.read_table(edited / DATA_FILE)
    actions = np.asarray(table["action"].to_pylist(), np.float32)
    actions[3, 0] += 1.0
    table = table.set_column(
        table.schema.get_field_index("action"), "action", pa.array(actions.tolist(), pa.list_(pa.float32(), 8))
    )
    pq.write_table(table, edited / DATA_FILE)
    result = CliRunner().invoke(app, ["demos", "import", str(edited), "--out", str(tmp_path / "y.h5")])
    assert result.exit_code != 0 and "episode 0's state or action columns differ" in result.output


LEROBOT_PYTHON = os.environ.get("FOCI_LEROBOT_PYTHON", "")
CHECK = Path(__file__).resolve().parents[1] / "scripts" / "lerobot_load_check.py"


@pytest.mark.skipif(
    not LEROBOT_PYTHON, reason="FOCI_LEROBOT_PYTHON names no Python with lerobot (docs/lerobot.md: how to make one)"
)
def test_lerobots_own_dataset_class_loads_the_export(tmp_path):
    path, pairs = _file(tmp_path)
    out = tmp_path / "ds"
    export_lerobot(path, out, instruction="stack the cube")
    run = subprocess.run(
        [LEROBOT_PYTHON, str(CHECK), str(out), "--png", str(tmp_path / "f.png")],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
        env={**os.environ, "HF_HUB_OFFLINE": "1"},
    )
    assert run.returncode == 0, run.stderr[-3000:]
    total = sum(d.length for d, _ in pairs)
    assert f"ds: {total} frames, 2 episodes, fps {FPS}" in run.stdout, run.stdout
    assert f"image (3, {H}, {W}), state (15,), action (8,), depth ({H * W},)" in run.stdout, run.stdout
    assert "task 'stack the cube'" in run.stdout and (tmp_path / "f.png").is_file()
