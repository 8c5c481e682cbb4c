"""Demo files: one HDF5 file per dataset, laid out like ManiSkill's trajectory files.

Layout (ManiSkill's `traj_N` groups with `actions`, `success`, `terminated`, `truncated` and a
JSON sidecar `<file>.json` with `env_info` and `episodes`, so its replay tool can re-run the
actions from each episode's seed), plus Foci's own data under `traj_N/foci`:

    /                       attrs: format="foci-demos", format_version, foci/mani_skill/sapien
                            versions, env_id, task, robot, control_mode
    /meshes/<sha1>/{vertices,faces[,vertex_colors]}   object meshes, stored once, referenced by hash
                                                   (attrs: joint, JSON, for a link on a joint)
    /traj_N/actions                      (T-1, A) controller actions
    /traj_N/success, terminated, truncated   (T-1,) bool
    /traj_N/env_states/{actors,articulations}/<name>   (T, D) the simulator's state at each step
    /traj_N/foci            attrs: task, seed, success, subtask_ends, meta (JSON), mesh_refs (JSON)
        tcp_poses (T,4,4), gripper_closed (T,), qpos (T,dof), objects/<name> (T,4,4)
        observations/<step>/  attrs: step, gripper_closed[, gripper_width]; tcp_pose, qpos, clouds/<name>,
                              [colors/<name>], object_poses/<name>, camera/{intrinsics,extrinsics} (+ width/height),
                              [robot_cloud], [frame/{points,[colors],pixels,
                              [segmentation/{objects/<name>,[robot],[scene]}]}]

`frame` (format version 2) is the camera's raw picture a grounding reads (`Observation.frame`),
its points stored as float32 like the clouds; a version 1 file has none, and loads without it.

Reading never imports the simulator.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

import foci_core
from foci_core.data.demo_checks import demo_problem
from foci_core.errors import DataFileError
from foci_core.files import atomic_output, write_text_atomic
from foci_core.geometry.se3 import Pose
from foci_core.parts.privileged import GuardedSegmentation, unguarded
from foci_core.types import CameraFrame, CameraInfo, Demo, Joint, Mesh, Observation

FORMAT = "foci-demos"
FORMAT_VERSION = 2  # 2: observations keep their camera frames


def _h5py():
    import h5py

    return h5py


def _mesh_key(mesh: Mesh) -> str:
    h = hashlib.sha1()
    h.update(np.ascontiguousarray(mesh.vertices, np.float64).tobytes())
    h.update(np.ascontiguousarray(mesh.faces, np.int64).tobytes())
    if mesh.vertex_colors is not None:  # same shape, other colours: another mesh
        h.update(np.ascontiguousarray(mesh.vertex_colors, np.uint8).tobytes())
    if mesh.joint is not None:  # the same link on another joint: another model
        h.update(json.dumps(mesh.joint.to_dict(), sort_keys=True).encode())
    return h.hexdigest()


def _json_safe(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.integer, np.floating, np.bool_)):
        return value.item()
    return value


def _write_observation(group, obs: Observation) -> None:
    group.attrs["step"] = int(obs.step)
    group.attrs["gripper_closed"] = bool(obs.gripper_closed)
    if obs.gripper_width is not None:  # the fingers' measured opening (m); older files have none
        group.attrs["gripper_width"] = float(obs.gripper_width)
    group["tcp_pose"] = obs.tcp_pose.matrix
    group["qpos"] = np.asarray(obs.qpos, np.float64)
    clouds = group.create_group("clouds")
    for name, pts in obs.clouds.items():
        clouds.create_dataset(name, data=np.asarray(pts, np.float32).reshape(-1, 3), compression="gzip")
    if obs.colors is not None:
        colors = group.create_group("colors")
        for name, rgb in obs.colors.items():
            colors.create_dataset(name, data=np.asarray(rgb, np.uint8).reshape(-1, 3), compression="gzip")
    poses = group.create_group("object_poses")
    for name, pose in obs.object_poses.items():
        poses[name] = pose.matrix
    if obs.camera is not None:
        cam = group.create_group("camera")
        cam["intrinsics"] = obs.camera.intrinsics
        cam["extrinsics"] = obs.camera.extrinsics.matrix
        cam.attrs["width"] = int(obs.camera.width)
        cam.attrs["height"] = int(obs.camera.height)
    if obs.rgb is not None:
        group.create_dataset("rgb", data=obs.rgb, compression="gzip")
    if obs.robot_cloud is not None:
        group.create_dataset(
            "robot_cloud", data=np.asarray(obs.robot_cloud, np.float32).reshape(-1, 3), compression="gzip"
        )
    if obs.frame is not None:
        _write_frame(group.create_group("frame"), obs.frame)


def _write_frame(group, frame: CameraFrame) -> None:
    group.create_dataset("points", data=np.asarray(frame.points, np.float32).reshape(-1, 3), compression="gzip")
    if frame.colors is not None:
        group.create_dataset("colors", data=np.asarray(frame.colors, np.uint8).reshape(-1, 3), compression="gzip")
    group.create_dataset(
        "pixels", data=np.asarray(frame.pixels, np.int32).reshape(-1, 2), compression="gzip", shuffle=True
    )
    if isinstance(frame.segmentation, GuardedSegmentation):
        objects, robot, scene = frame.segmentation.unguarded()
        seg = group.create_group("segmentation")
        og = seg.create_group("objects")
        for name, idx in objects.items():
            og.create_dataset(name, data=np.asarray(idx, np.int32), compression="gzip", shuffle=True)
        for name, part in (("robot", robot), ("scene", scene)):
            if part is not None:
                seg.create_dataset(name, data=np.asarray(part, np.int32), compression="gzip", shuffle=True)


def _read_frame(group, camera: CameraInfo | None) -> CameraFrame:
    if camera is None:
        raise KeyError("camera (a frame needs its calibration)")
    segmentation = None
    if "segmentation" in group:
        seg = group["segmentation"]
        segmentation = GuardedSegmentation(
            {n: np.asarray(d, np.int64) for n, d in seg["objects"].items()},
            np.asarray(seg["robot"], np.int64) if "robot" in seg else None,
            np.asarray(seg["scene"], np.int64) if "scene" in seg else None,
        )
    return CameraFrame(
        points=np.asarray(group["points"], np.float64),
        colors=np.asarray(group["colors"], np.uint8) if "colors" in group else None,
        pixels=np.asarray(group["pixels"], np.int32),
        info=camera,
        segmentation=segmentation,
    )


def _read_observation(group) -> Observation:
    camera = None
    if "camera" in group:
        c = group["camera"]
        camera = CameraInfo(
            np.asarray(c["intrinsics"]),
            Pose(np.asarray(c["extrinsics"])),
            int(c.attrs["width"]),
            int(c.attrs["height"]),
        )
    return Observation(
        step=int(group.attrs["step"]),
        clouds={n: np.asarray(d, np.float64) for n, d in group["clouds"].items()},
        camera=camera,
        tcp_pose=Pose(np.asarray(group["tcp_pose"])),
        gripper_closed=bool(group.attrs["gripper_closed"]),
        qpos=np.asarray(group["qpos"]),
        object_poses={n: Pose(np.asarray(d)) for n, d in group["object_poses"].items()},
        rgb=np.asarray(group["rgb"]) if "rgb" in group else None,
        colors={n: np.asarray(d, np.uint8) for n, d in group["colors"].items()} if "colors" in group else None,
        robot_cloud=np.asarray(group["robot_cloud"], np.float64) if "robot_cloud" in group else None,
        frame=_read_frame(group["frame"], camera) if "frame" in group else None,
        gripper_width=float(group.attrs["gripper_width"]) if "gripper_width" in group.attrs else None,
    )


def _read_env_states(group) -> dict[str, np.ndarray] | None:
    """`traj_N/env_states/<kind>/<name>` as {"<kind>/<name>": (T, D)}; None in a file without them."""
    if "env_states" not in group:
        return None
    return {
        f"{kind}/{name}": np.asarray(data) for kind, sub in group["env_states"].items() for name, data in sub.items()
    }


def _flag(value: Any, what: str) -> bool:
    """An attribute written as a bool (h5py gives numpy's), read back as one: text such as
    "no" would otherwise read as true."""
    if isinstance(value, (bool, np.bool_)) or (isinstance(value, (int, np.integer)) and value in (0, 1)):
        return bool(value)
    raise TypeError(f"the attribute '{what}' is {_plain(value)!r}, expected true or false")


def _whole(value: Any, what: str) -> int:
    if isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_)):
        return int(value)
    raise TypeError(f"the attribute '{what}' is {_plain(value)!r}, expected a whole number")


def _read_mesh(group) -> Mesh:
    colors = np.asarray(group["vertex_colors"], np.uint8) if "vertex_colors" in group else None
    joint = Joint.from_dict(json.loads(group.attrs["joint"])) if "joint" in group.attrs else None
    return Mesh(np.asarray(group["vertices"]), np.asarray(group["faces"]), vertex_colors=colors, joint=joint)


def write_demos(path: str | Path, demos: Iterable[Demo], *, env_info: dict[str, Any], versions: dict[str, str]) -> int:
    """Write `demos` to a new HDF5 file at `path` (and its JSON sidecar); return how many.

    `env_info`: env_id, task, robot, control_mode, and the env kwargs ManiSkill's replay needs.
    """
    h5py = _h5py()

    path = Path(path)
    episodes = []
    count = 0
    with atomic_output(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["format"] = FORMAT
        f.attrs["format_version"] = FORMAT_VERSION
        f.attrs["foci_version"] = foci_core.__version__
        for k, v in versions.items():
            f.attrs[f"{k}_version"] = str(v)
        for k in ("env_id", "task", "robot", "control_mode"):
            f.attrs[k] = str(env_info.get(k, ""))
        meshes = f.create_group("meshes")
        for i, demo in enumerate(demos):
            g = f.create_group(f"traj_{i}")
            actions = demo.actions if demo.actions is not None else np.zeros((max(demo.length - 1, 0), 0))
            g["actions"] = np.asarray(actions, np.float32)
            n_act = len(actions)
            success = np.zeros(n_act, bool)
            if n_act and demo.success:
                success[-1] = True
            g["success"] = success
            g["terminated"] = success.copy()
            truncated = np.zeros(n_act, bool)
            if n_act:
                truncated[-1] = True
            g["truncated"] = truncated
            if demo.env_states is not None:  # ManiSkill's layout: its replay's --use-env-states reads it
                for key, states in unguarded(demo.env_states).items():
                    g[f"env_states/{key}"] = np.asarray(states, np.float32)
            fg = g.create_group("foci")
            fg.attrs["task"] = demo.task
            fg.attrs["seed"] = int(demo.seed)
            fg.attrs["success"] = bool(demo.success)
            fg.attrs["subtask_ends"] = np.asarray(demo.subtask_ends, np.int64)
            fg.attrs["meta"] = json.dumps(_json_safe(demo.meta))
            refs = {}
            for name, mesh in demo.meshes.items():
                key = _mesh_key(mesh)
                if key not in meshes:
                    mg = meshes.create_group(key)
                    mg["vertices"] = np.asarray(mesh.vertices, np.float64)
                    mg["faces"] = np.asarray(mesh.faces, np.int64)
                    if mesh.vertex_colors is not None:
                        mg["vertex_colors"] = np.asarray(mesh.vertex_colors, np.uint8)
                    if mesh.joint is not None:
                        mg.attrs["joint"] = json.dumps(mesh.joint.to_dict())
                refs[name] = key
            fg.attrs["mesh_refs"] = json.dumps(refs)
            fg["tcp_poses"] = demo.tcp_poses.matrix
            fg["gripper_closed"] = np.asarray(demo.gripper_closed, bool)
            fg["qpos"] = np.asarray(demo.qpos, np.float64)
            og = fg.create_group("objects")
            for name, poses in demo.object_poses.items():
                og[name] = poses.matrix
            obs_group = fg.create_group("observations")
            for step, obs in sorted(demo.observations.items()):
                _write_observation(obs_group.create_group(str(int(step))), obs)
            episodes.append(
                {
                    "episode_id": i,
                    "episode_seed": int(demo.seed),
                    "reset_kwargs": {"seed": int(demo.seed)},
                    "control_mode": env_info.get("control_mode", ""),
                    "elapsed_steps": n_act,
                    "success": bool(demo.success),
                    # the env kwargs of this episode (a per-episode object scale): ManiSkill's
                    # replay takes one set for the file, from env_info
                    "info": {
                        "task": demo.task,
                        **({"env_kwargs": demo.meta["env_kwargs"]} if demo.meta.get("env_kwargs") else {}),
                    },
                }
            )
            count += 1
    sidecar = {
        "env_info": {
            "env_id": env_info.get("env_id", ""),
            "max_episode_steps": int(env_info.get("max_episode_steps", 0)),
            "env_kwargs": dict(env_info.get("env_kwargs", {})),
        },
        "source_type": "motionplanning",
        "source_desc": "Foci scripted expert (privileged state)",
        "episodes": episodes,
    }
    write_text_atomic(path.with_suffix(".json"), json.dumps(sidecar, indent=2))
    return count


def _problem(exc: Exception) -> str:
    """h5py's KeyError text, shortened: "object 'foci' doesn't exist"."""
    text = str(exc).strip("'\" ")
    if "(" in text and text.endswith(")"):
        text = text[text.rindex("(") + 1 : -1]
    return text or type(exc).__name__


class DemoFile:
    """A demo file opened for reading: `len(f)`, `f.load(k)`, `f.info()`, `f.attrs`.

    Opening checks the file's layout (format tag and version, demo group names), and every
    read of a demo turns a missing or malformed part into one DataFileError naming the demo."""

    def __init__(self, path: str | Path):
        h5py = _h5py()
        self.path = Path(path)
        if self.path.is_dir():
            raise DataFileError(f"{self.path} is a folder, not a demo file")
        if not self.path.is_file():
            raise DataFileError(f"demo file {self.path} does not exist")
        try:
            self._file = h5py.File(self.path, "r")
        except OSError as exc:
            raise DataFileError(
                f"{self.path} is not a readable HDF5 file ({exc.__class__.__name__}: "
                f"{str(exc).splitlines()[0]}); expected a file written by `foci demos collect`"
            ) from None
        try:
            self._check_layout()
        except DataFileError:
            self._file.close()
            raise

    def _check_layout(self) -> None:
        fmt = self._file.attrs.get("format")
        if isinstance(fmt, bytes):
            fmt = fmt.decode(errors="replace")
        if not isinstance(fmt, str) or fmt != FORMAT:  # an array attribute compares element-wise
            fmt = _plain(fmt)
            raise DataFileError(
                f"{self.path} is an HDF5 file but not a Foci demo file (attribute "
                f"'format' is {fmt!r}, expected {FORMAT!r}); write one with `foci demos collect`"
            )
        raw_version = self._file.attrs.get("format_version", 0)
        try:
            version = int(raw_version)
            if version != raw_version:
                raise ValueError
        except (TypeError, ValueError):
            raise DataFileError(
                f"{self.path}: attribute 'format_version' is {_plain(raw_version)!r}, expected an "
                f"integer (this Foci writes {FORMAT_VERSION})"
            ) from None
        if version > FORMAT_VERSION:
            raise DataFileError(
                f"{self.path} has demo format version {version}; this Foci reads up to {FORMAT_VERSION}: upgrade Foci"
            )
        self.attrs = {
            k: (v.decode(errors="replace") if isinstance(v, bytes) else v) for k, v in self._file.attrs.items()
        }
        keys = [k for k in self._file if k.startswith("traj_")]
        odd = [k for k in keys if not k[5:].isdigit()]
        if odd:
            raise DataFileError(
                f"{self.path}: group '{odd[0]}' is not a demo group (expected traj_0, "
                "traj_1, ...); the file was not written by `foci demos collect`"
            )
        self._keys = sorted(keys, key=lambda k: int(k[5:]))

    def __len__(self) -> int:
        return len(self._keys)

    def __enter__(self) -> DemoFile:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self._file.close()

    def _group(self, k: int):
        if not 0 <= k < len(self._keys):
            if not self._keys:
                raise DataFileError(f"{self.path} holds no demos; there is no demo {k}")
            raise DataFileError(f"{self.path} has demos 0..{len(self._keys) - 1}; there is no demo {k}")
        return self._file[self._keys[k]]

    def _corrupt(self, k: int, exc: Exception) -> DataFileError:
        return DataFileError(f"{self.path}: demo {k} ({self._keys[k]}) is incomplete or corrupt: {_problem(exc)}")

    def load(self, k: int) -> Demo:
        """Demo `k`, checked (`demo_problem`) before anyone uses it."""
        demo = self._load(k)
        problem = demo_problem(demo)
        if problem:
            raise DataFileError(
                f"{self.path}: demo {k} ({self._keys[k]}): {problem}; the file is damaged: "
                "record the demos again (`foci demos collect`)"
            )
        return demo

    def _load(self, k: int) -> Demo:
        g = self._group(k)
        try:
            fg = g["foci"]
            refs = json.loads(fg.attrs["mesh_refs"])
            meshes = {n: _read_mesh(self._file["meshes"][key]) for n, key in refs.items()}
            observations = {int(s): _read_observation(og) for s, og in fg["observations"].items()}
            return Demo(
                task=str(fg.attrs["task"]),
                seed=_whole(fg.attrs["seed"], "seed"),
                tcp_poses=Pose(np.asarray(fg["tcp_poses"])),
                gripper_closed=np.asarray(fg["gripper_closed"], bool),
                qpos=np.asarray(fg["qpos"]),
                object_poses={n: Pose(np.asarray(d)) for n, d in fg["objects"].items()},
                subtask_ends=[int(t) for t in fg.attrs["subtask_ends"]],
                observations=observations,
                success=_flag(fg.attrs["success"], "success"),
                meta=json.loads(fg.attrs["meta"]),
                meshes=meshes,
                actions=np.asarray(g["actions"]),
                env_states=_read_env_states(g),
            )
        except (KeyError, ValueError, TypeError, AttributeError, IndexError, OSError) as exc:
            raise self._corrupt(k, exc) from None

    def demos(self) -> list[Demo]:
        return [self.load(k) for k in range(len(self))]

    def info(self) -> dict[str, Any]:
        rows = []
        for k, key in enumerate(self._keys):
            try:
                fg = self._file[key]["foci"]
                rows.append(
                    {
                        "demo": k,
                        "seed": _whole(fg.attrs["seed"], "seed"),
                        "success": _flag(fg.attrs["success"], "success"),
                        "steps": int(fg["tcp_poses"].shape[0]),
                        "subtask_ends": [int(t) for t in fg.attrs["subtask_ends"]],
                        "observations": sorted(int(s) for s in fg["observations"]),
                    }
                )
            except (KeyError, ValueError, TypeError, AttributeError, IndexError, OSError) as exc:
                raise self._corrupt(k, exc) from None
        head = {k: _plain(v) for k, v in self.attrs.items()}
        return {
            "path": str(self.path),
            **head,
            "demos": len(rows),
            "successes": sum(r["success"] for r in rows),
            "episodes": rows,
        }


def _plain(value: Any) -> Any:
    """An HDF5 attribute as JSON-able data."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    return value.item() if hasattr(value, "item") else value


def read_demos(path: str | Path) -> list[Demo]:
    with DemoFile(path) as f:
        return f.demos()
