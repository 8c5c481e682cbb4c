"""Demo files round-trip and reject what is not theirs (no simulator needed)."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from foci_core.data.demofile import DemoFile, read_demos, write_demos
from foci_core.errors import DataFileError
from foci_core.geometry.se3 import Pose
from foci_core.types import CameraInfo, Demo, Mesh, Observation


def _random_poses(rng, n):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return Pose.from_pos_quat(rng.normal(size=(n, 3)), q, order="wxyz")


def _demo(seed: int, success: bool = True) -> Demo:
    rng = np.random.default_rng(seed)
    steps = 30 + seed
    tcp = _random_poses(rng, steps)
    objects = {"cube_a": _random_poses(rng, steps), "cube_b": _random_poses(rng, steps)}
    cam = CameraInfo(np.array([[100.0, 0, 80], [0, 100, 60], [0, 0, 1]]), _random_poses(rng, 1)[0], 160, 120)
    obs = {
        t: Observation(
            step=t,
            clouds={"cube_a": rng.normal(size=(50, 3)), "cube_b": np.zeros((0, 3))},
            camera=cam,
            tcp_pose=tcp[t],
            gripper_closed=t > 10,
            qpos=rng.normal(size=7),
            object_poses={k: v[t] for k, v in objects.items()},
            robot_cloud=rng.normal(size=(20, 3)) if t == 0 else None,
            gripper_width=0.08 if t == 0 else None,  # measured at one step, unknown at the other
        )
        for t in (0, 12)
    }
    box = Mesh(rng.normal(size=(8, 3)), rng.integers(0, 8, size=(12, 3)))
    return Demo(
        task="stack-cube",
        seed=seed,
        tcp_poses=tcp,
        gripper_closed=np.arange(steps) > 10,
        qpos=rng.normal(size=(steps, 7)),
        object_poses=objects,
        subtask_ends=[10, steps - 5],
        observations=obs,
        success=success,
        meta={"env_id": "StackCube-v1", "events": [[10, "close"]]},
        meshes={"cube_a": box, "cube_b": box},
        actions=rng.normal(size=(steps - 1, 8)).astype(np.float32),
    )


ENV = {
    "env_id": "StackCube-v1",
    "task": "stack-cube",
    "robot": "panda",
    "control_mode": "pd_joint_pos",
    "env_kwargs": {"control_mode": "pd_joint_pos"},
}


def test_round_trip(tmp_path):
    demos = [_demo(0), _demo(3, success=False)]
    path = tmp_path / "d.h5"
    assert write_demos(path, demos, env_info=ENV, versions={"mani_skill": "3.0.1", "sapien": "3.0.3"}) == 2
    back = read_demos(path)
    assert len(back) == 2
    for a, b in zip(demos, back):
        assert (a.task, a.seed, a.success, a.subtask_ends) == (b.task, b.seed, b.success, b.subtask_ends)
        assert a.tcp_poses.allclose(b.tcp_poses)
        np.testing.assert_array_equal(a.gripper_closed, b.gripper_closed)
        np.testing.assert_allclose(a.qpos, b.qpos)
        np.testing.assert_allclose(a.actions, b.actions)
        for name in a.object_poses:
            assert a.object_poses[name].allclose(b.object_poses[name])
        assert sorted(a.observations) == sorted(b.observations)
        for t, oa in a.observations.items():
            ob = b.observations[t]
            np.testing.assert_allclose(oa.clouds["cube_a"], ob.clouds["cube_a"], atol=1e-6)
            assert ob.clouds["cube_b"].shape == (0, 3)
            np.testing.assert_allclose(oa.camera.intrinsics, ob.camera.intrinsics)
            assert oa.camera.extrinsics.allclose(ob.camera.extrinsics)
            assert ob.gripper_closed == oa.gripper_closed
            assert ob.gripper_width == oa.gripper_width
            if oa.robot_cloud is None:
                assert ob.robot_cloud is None
            else:
                np.testing.assert_allclose(oa.robot_cloud, ob.robot_cloud, atol=1e-6)
        np.testing.assert_allclose(a.meshes["cube_a"].vertices, b.meshes["cube_a"].vertices)
        assert b.meta == a.meta
    with h5py.File(path) as f:  # one mesh stored once, referenced twice per demo
        assert len(f["meshes"]) == 2
        assert f["traj_0/success"][-1] and not f["traj_1/success"][-1]
    sidecar = json.loads(path.with_suffix(".json").read_text())
    assert sidecar["env_info"]["env_id"] == "StackCube-v1"
    assert [e["episode_seed"] for e in sidecar["episodes"]] == [0, 3]


def test_bad_files(tmp_path):
    with pytest.raises(DataFileError, match="does not exist"):
        DemoFile(tmp_path / "missing.h5")
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not hdf5 at all")
    with pytest.raises(DataFileError, match="not a readable HDF5"):
        DemoFile(junk)
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["traj_0/actions"] = np.zeros((3, 8))
    with pytest.raises(DataFileError, match="not a Foci demo file"):
        DemoFile(foreign)
    path = tmp_path / "d.h5"
    write_demos(path, [_demo(1)], env_info=ENV, versions={})
    with DemoFile(path) as f:
        with pytest.raises(DataFileError, match="no demo 5"):
            f.load(5)
    with h5py.File(path, "a") as f:
        del f["traj_0/foci/tcp_poses"]
    with DemoFile(path) as f:
        with pytest.raises(DataFileError, match="incomplete or corrupt"):
            f.load(0)


def test_cli_info_and_show(tmp_path):
    from foci_cli.app import app

    path = tmp_path / "d.h5"
    write_demos(path, [_demo(0), _demo(2)], env_info=ENV, versions={"mani_skill": "3.0.1"})
    runner = CliRunner()
    result = runner.invoke(app, ["demos", "info", str(path), "--json"])
    assert result.exit_code == 0, result.output
    info = json.loads(result.output)
    assert info["demos"] == 2 and info["env_id"] == "StackCube-v1"
    assert [e["seed"] for e in info["episodes"]] == [0, 2]
    png = tmp_path / "d.png"
    result = runner.invoke(app, ["demos", "show", str(path), "--demo", "1", "--out", str(png)])
    assert result.exit_code == 0, result.output
    assert png.stat().st_size > 10_000
    bad = tmp_path / "bad.h5"
    bad.write_text("x")
    result = runner.invoke(app, ["demos", "info", str(bad)])
    assert result.exit_code == 2


def test_show_draws_with_equal_axes():
    """A demo spread far more along one axis than the others is drawn in a cube of space: the
    three axes span the same length and the box is as deep as it is wide and high."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from foci_cli.commands.demos import demo_figure

    demo = _demo(0)
    demo.tcp_poses = Pose.from_rt(
        None, np.stack([np.linspace(0, 2.0, demo.length), np.zeros(demo.length), np.zeros(demo.length)], axis=1)
    )
    fig = demo_figure(demo, plt)
    ax = fig.axes[0]
    spans = [np.diff(lim)[0] for lim in (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())]
    assert spans[0] >= 2.0 and np.allclose(spans, spans[0])
    assert np.allclose(ax.get_box_aspect() / ax.get_box_aspect()[0], 1.0)
    plt.close(fig)


def test_collect_unknown_task_lists_the_tasks(tmp_path):
    from foci_cli.app import app

    result = CliRunner().invoke(
        app, ["demos", "collect", "--task", "stack-cubes", "-n", "1", "--out", str(tmp_path / "x.h5")]
    )
    assert result.exit_code == 2
    assert "unknown task 'stack-cubes'" in result.output and "stack-cube" in result.output


def test_compare_tells_the_same_demos_recorded_again_from_other_ones(tmp_path):
    import dataclasses

    from foci_cli.app import app
    from foci_core.data.demo_digest import compare_files, content_digest

    first, again, other = tmp_path / "a.h5", tmp_path / "b.h5", tmp_path / "c.h5"
    write_demos(first, [_demo(0)], env_info=ENV, versions={})
    write_demos(
        again, [dataclasses.replace(_demo(0), meta={**_demo(0).meta, "seconds": 12.5})], env_info=ENV, versions={}
    )
    moved = _demo(0)
    shifted = moved.object_poses["cube_b"].matrix.copy()
    shifted[:, 0, 3] += 0.002
    write_demos(
        other,
        [dataclasses.replace(moved, object_poses={**moved.object_poses, "cube_b": Pose(shifted)})],
        env_info=ENV,
        versions={},
    )
    assert compare_files(first, again) == [] and content_digest(first) == content_digest(again)
    rows = compare_files(first, other)
    assert [r["item"] for r in rows] == ["traj_0/foci/objects/cube_b"] and "up to 0.002" in rows[0]["difference"]
    assert content_digest(first) != content_digest(other)
    said = CliRunner().invoke(app, ["demos", "compare", str(first), str(again)])
    assert said.exit_code == 0 and "hold the same demonstrations" in said.output
    missing = CliRunner().invoke(app, ["demos", "compare", str(first), str(tmp_path / "none.h5")])
    assert missing.exit_code != 0 and "no such demo file" in missing.output and "Traceback" not in missing.output


def test_env_states_are_kept_in_maniskills_layout(tmp_path):
    """The simulator's state at every step goes where ManiSkill's replay tool reads it
    (`traj_N/env_states/<kind>/<name>`, one row per step) and comes back with the demo."""
    demo = _demo(0)
    rng = np.random.default_rng(1)
    states = {
        "actors/cube_a": rng.normal(size=(demo.length, 13)).astype(np.float32),
        "articulations/panda": rng.normal(size=(demo.length, 31)).astype(np.float32),
    }
    demo.env_states = states
    path = tmp_path / "d.h5"
    write_demos(path, [demo, _demo(2)], env_info=ENV, versions={})
    with h5py.File(path, "r") as f:
        assert f["traj_0/env_states/actors/cube_a"].shape == (demo.length, 13)
        assert f["traj_0/env_states/articulations/panda"].shape[0] == len(f["traj_0/actions"]) + 1
        assert "env_states" not in f["traj_1"]  # a demo recorded without them
    back = read_demos(path)
    assert set(back[0].env_states) == set(states)
    assert all(np.array_equal(back[0].env_states[k], v) for k, v in states.items())
    assert back[1].env_states is None
