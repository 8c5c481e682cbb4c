"""Grounding: the part kind, the raw camera frame, the render-ids upper bound, and the guard that
keeps the renderer's segmentation (and every other privileged read) from a policy or a part."""

from __future__ import annotations

import numpy as np
import pytest

from foci_core.errors import DataFileError, RecipeError
from foci_core.geometry.se3 import Pose
from foci_core.parts.grounding import Grounder, frames_missing
from foci_core.parts.privileged import (
    GuardedSegmentation,
    GuardedSimulator,
    PrivilegedAccessError,
    grant_part,
    granted,
    privileged,
)
from foci_core.types import CameraFrame, CameraInfo, Demo, Observation, RobotState

CUBE_TASK = "stack-cube"


def _frame(segmented: bool = True) -> CameraFrame:
    """A 4x5 picture: the first six points on cube_a, two on the robot, the rest table."""
    rows, cols = np.divmod(np.arange(20), 5)
    points = np.column_stack([cols * 0.01, rows * 0.01, np.where(np.arange(20) < 6, 0.05, 0.0)])
    colors = np.tile(np.array([[200, 30, 30]], np.uint8), (20, 1))
    info = CameraInfo(np.eye(3), Pose(), 5, 4)
    seg = (
        GuardedSegmentation(
            {"cube_a": np.arange(6), "cube_b": np.zeros(0, np.int64)}, np.array([6, 7]), np.arange(8, 20)
        )
        if segmented
        else None
    )
    return CameraFrame(points, colors, np.column_stack([rows, cols]).astype(np.int32), info, segmentation=seg)


def _observation(frame: CameraFrame | None) -> Observation:
    return Observation(
        step=0,
        clouds={"cube_a": np.ones((3, 3))},
        camera=None,
        tcp_pose=Pose(),
        gripper_closed=False,
        qpos=np.zeros(7),
        object_poses={"cube_a": Pose()},
        frame=frame,
    )


def _robot() -> RobotState:
    return RobotState(np.zeros(7), Pose(), False, {}, Pose())


# ------------------------------------------------------------------ the part kind


def test_the_grounding_kind_registers_and_resolves():
    from foci_core.parts.interfaces import Grounding
    from foci_core.plugins.registry import INTERFACES, KINDS, PART_KINDS, get_registry

    assert KINDS["grounding"] == "grounding" and "grounding" in PART_KINDS
    assert INTERFACES["grounding"] is Grounding
    registry = get_registry()
    spec, _ = registry.resolve("grounding", "render-ids")
    assert spec.name == "render-ids"
    assert isinstance(registry.build("grounding", "gt-masks"), Grounding)  # its alias


def test_a_bad_grounding_type_is_one_line(toy_registry):
    from foci_core.recipes.recipe import build_recipe
    from tests.toy_plugins import TOY_RECIPE

    with pytest.raises(RecipeError) as caught:
        build_recipe({**TOY_RECIPE, "grounding": {"type": "sam-magic"}}, "<test>", registry=toy_registry)
    message = str(caught.value)
    assert "\n" not in message and "grounding.type" in message and "sam-magic" in message
    assert "toy-ground" in message  # what is installed
    recipe = build_recipe(dict(TOY_RECIPE), "<test>", registry=toy_registry)
    assert recipe.parts["grounding"].name == "toy-ground"


# ------------------------------------------------------------------ render-ids and the guard


def test_render_ids_cuts_the_frame_by_its_segmentation_only_where_granted():
    from foci_core.plugins.registry import get_registry

    part = get_registry().build("grounding", "render-ids")
    frame = _frame()
    with pytest.raises(PrivilegedAccessError, match="'gt-masks' was not granted"):
        part.ground(frame, _robot(), get_registry().task(CUBE_TASK).spec, {})  # not built by the pipeline
    grant_part(part)
    found = part.ground(frame, _robot(), get_registry().task(CUBE_TASK).spec, {})
    assert np.array_equal(found.clouds["cube_a"], frame.points[:6]) and len(found.clouds["cube_b"]) == 0
    assert np.array_equal(found.colors["cube_a"], frame.colors[:6])
    assert np.array_equal(found.robot_cloud, frame.points[6:8]) and len(found.scene_cloud) == 12
    with pytest.raises(PrivilegedAccessError, match="segmentation"):
        frame.segmentation.read()  # outside the part's code, still closed


def test_the_grounder_replaces_the_simulators_cut_with_the_groundings():
    from foci_core.plugins.registry import get_registry
    from tests.toy_plugins import ToyGrounding, ToyGroundingConfig

    task = get_registry().task(CUBE_TASK).spec

    class Sim:
        def reset(self, task, seed):
            return _observation(_frame())

        def observe(self):
            return _observation(_frame())

        def robot_description(self):
            return {}

        def robot_base_pose(self):
            return Pose()

    sim = GuardedSimulator(Sim(), Grounder(ToyGrounding(ToyGroundingConfig(height=0.01))))
    observation = sim.reset(task, 0)
    assert set(observation.clouds) == {task.objects[0]}  # the grounding's, not the simulator's [1, 1, 1]s
    assert np.array_equal(observation.clouds[task.objects[0]], _frame().points[:6])
    assert len(observation.scene_cloud) == 14
    with pytest.raises(PrivilegedAccessError):
        observation.frame.segmentation.read()
    with pytest.raises(PrivilegedAccessError):
        observation.object_poses["cube_a"]


def test_the_escape_hatches_are_closed():
    """A policy holds the guarded simulator and may import foci_core: neither the simulator behind
    the guard nor a privileged read of its own choosing is within its reach."""

    class Sim:
        def object_poses(self):
            return {"cube": Pose()}

    guarded = GuardedSimulator(Sim())
    for hatch in ("inner", "_sim", "_simulator", "__dict__"):
        with pytest.raises(AttributeError):
            getattr(guarded, hatch)
    with pytest.raises(AttributeError):
        guarded.inner = Sim()
    with pytest.raises(PrivilegedAccessError):
        guarded.object_poses()
    # an upper-bound read the recipe did not grant
    with pytest.raises(PrivilegedAccessError, match="'gt-pose' was not granted"):
        with privileged("gt-pose"):
            pass
    # and a plugin's code cannot grant one to itself, nor grant a part of its own making
    plugin_code = {"__name__": "foci_policies.sneaky", "granted": granted, "grant_part": grant_part}
    with pytest.raises(PrivilegedAccessError, match="foci_policies.sneaky tried to grant"):
        exec("with granted({'gt-pose'}):\n    pass", plugin_code)
    from foci_core.plugins.registry import get_registry

    plugin_code["gt"] = get_registry().build("pose_estimator", "gt")
    with pytest.raises(PrivilegedAccessError, match="foci_policies.sneaky tried to grant"):
        exec("grant_part(gt)", plugin_code)


def test_demo_frames_round_trip_and_old_files_load(tmp_path):
    from foci_core.data.demofile import read_demos, write_demos
    from foci_core.plugins.registry import get_registry
    from tests.toy_plugins import ToyGrounding, ToyGroundingConfig

    task = get_registry().task(CUBE_TASK).spec
    frame = _frame()
    observation = _observation(frame)
    observation.camera = frame.info
    demo = Demo(
        task=CUBE_TASK,
        seed=4,
        tcp_poses=Pose.identity((2,)),
        gripper_closed=np.zeros(2, bool),
        qpos=np.zeros((2, 7)),
        object_poses={"cube_a": Pose.identity((2,))},
        subtask_ends=[1],
        observations={0: observation},
        success=True,
    )
    path = tmp_path / "demos.h5"
    write_demos(path, [demo], env_info={}, versions={})
    back = read_demos(path)[0].observations[0].frame
    assert np.allclose(back.points, frame.points, atol=1e-7) and np.array_equal(back.pixels, frame.pixels)
    assert np.array_equal(back.colors, frame.colors)
    with granted({"gt-masks"}), privileged("gt-masks"):
        objects, robot, scene = back.segmentation.read()
    with privileged("scoring"), pytest.raises(PrivilegedAccessError, match="only under the privileged reason"):
        back.segmentation.read()  # an honest reason, open to every policy, does not open the render ids
    assert objects["cube_a"].tolist() == list(range(6)) and robot.tolist() == [6, 7] and len(scene) == 12
    # a file written before frames were kept: render-ids keeps its clouds, another grounding says why not
    frameless = Demo(**{**demo.__dict__, "observations": {0: _observation(None)}})
    render_ids = get_registry().build("grounding", "render-ids")
    assert Grounder(render_ids).demo(frameless, task) is frameless
    with pytest.raises(DataFileError, match="recorded without camera frames") as caught:
        Grounder(ToyGrounding(ToyGroundingConfig())).demo(frameless, task, "old.h5")
    assert "\n" not in str(caught.value) and str(caught.value).startswith("old.h5: demo 4")
    # the demos stage records such a file again rather than train on it
    assert "keep no camera frame" in frames_missing([frameless], ToyGrounding(ToyGroundingConfig()))
    assert frames_missing([frameless], render_ids) is None
    assert frames_missing(read_demos(path), ToyGrounding(ToyGroundingConfig())) is None
    grounded = Grounder(ToyGrounding(ToyGroundingConfig(height=0.01))).demo(read_demos(path)[0], task)
    assert len(grounded.observations[0].clouds[task.objects[0]]) == 6


# ------------------------------------------------------------------ on the simulator


def _parts(grounding: str):
    from foci_core.recipes.recipe import build_recipe
    from foci_core.running.built_parts import Parts
    from tests.conftest import simulator_or_skip
    from tests.test_pipeline_sim import SMALL

    recipe = build_recipe(
        dict(SMALL, tasks=[CUBE_TASK], grounding={"type": grounding}, pose_estimator={"type": "registration"}), "<test>"
    )
    return Parts(recipe, shared={"simulator": simulator_or_skip([CUBE_TASK])})


@pytest.mark.sim
def test_the_frame_holds_the_cameras_pixels_and_render_ids_gives_todays_clouds():
    from foci_core.plugins.registry import get_registry

    parts = _parts("render-ids")
    task = get_registry().task(CUBE_TASK).spec
    seen = parts.simulator.reset(task, 3)
    truth = parts.true_simulator().observe()  # the simulator's own cut of the same scene
    frame = seen.frame
    info = frame.info
    assert 0 < len(frame.points) <= info.width * info.height
    assert frame.pixels[:, 0].max() < info.height and frame.pixels[:, 1].max() < info.width
    assert len(np.unique(frame.pixels[:, 0] * info.width + frame.pixels[:, 1])) == len(frame.pixels)
    # each point projects back into its own pixel through the camera's calibration
    in_camera = (frame.points - info.extrinsics.translation) @ info.extrinsics.rotation
    uv = in_camera[:, :2] / in_camera[:, 2:3] @ info.intrinsics[:2, :2].T + info.intrinsics[:2, 2]
    assert np.abs(uv - frame.pixels[:, ::-1] - 0.5).max() < 0.51
    for name in task.objects:
        assert len(truth.clouds[name]) >= 20
        assert np.array_equal(seen.clouds[name], truth.clouds[name]), name
        assert np.array_equal(seen.colors[name], truth.colors[name]), name
    assert np.array_equal(seen.scene_cloud, truth.scene_cloud)
    assert np.array_equal(seen.robot_cloud, truth.robot_cloud)


@pytest.mark.sim
def test_under_the_camera_alone_the_segmentation_is_closed():
    from foci_core.plugins.registry import get_registry

    parts = _parts("model-search")
    task = get_registry().task(CUBE_TASK).spec
    seen = parts.simulator.reset(task, 3)
    with pytest.raises(PrivilegedAccessError, match="segmentation"):
        seen.frame.segmentation.read()
    with pytest.raises(PrivilegedAccessError, match="'gt-masks' was not granted"):
        with privileged("gt-masks"):
            pass
    truth = parts.true_simulator().observe()
    for name in task.objects:  # found from the camera, not handed over
        assert seen.clouds[name] is not truth.clouds[name]
        assert len(seen.clouds[name]) > 0.8 * len(truth.clouds[name]), name


TINY_POLICIES = {
    "foci": {"width": 32, "heads": 2, "num_points": 128, "samples": 2, "training": {"steps": 5, "batch_size": 4}},
    "goal-only": {"width": 32, "heads": 2, "num_points": 128, "samples": 2, "training": {"steps": 5, "batch_size": 4}},
    "replay": {"iterations": 10},
    "keyframe-bc": {"width": 16, "num_points": 256, "steps": 5, "validation_scenes": 2, "batch_size": 2},
}


@pytest.mark.sim
@pytest.mark.slow
def test_every_builtin_policy_trains_and_runs_through_the_guard_on_the_camera_alone(tmp_path):
    """Each policy Foci ships, trained on a demo grounded from its frames and run for an episode,
    under `model-search`: no read of the render ids, no upper-bound read at all."""
    from foci_core.parts.privileged import HONEST_REASONS, counting_reads, guard_demo
    from foci_core.plugins.registry import get_registry
    from foci_core.recipes.recipe import build_recipe
    from foci_core.running.built_parts import Parts
    from tests.conftest import simulator_or_skip
    from tests.test_pipeline_sim import SMALL

    registry = get_registry()
    shipped = {n for n, spec in registry.plugins["policy"].items() if spec.distribution == "foci"}
    assert shipped == set(TINY_POLICIES)
    task = registry.task(CUBE_TASK).spec
    simulator = simulator_or_skip([CUBE_TASK])
    demo = simulator.expert_demo(task, 0)
    assert demo.success and all(o.frame is not None for o in demo.observations.values())
    for name, params in TINY_POLICIES.items():
        recipe = build_recipe(
            dict(
                SMALL,
                tasks=[CUBE_TASK],
                grounding={"type": "model-search"},
                pose_estimator={"type": "registration"},
                policy={"type": name, **params},
            ),
            "<test>",
        )
        parts = Parts(recipe, shared={"simulator": simulator})
        with counting_reads() as reads:
            demos = [guard_demo(d) for d in parts.grounded_demos([demo], task)]
            checkpoint = parts.policy.train(demos, task, tmp_path / name)
            parts.policy.load(checkpoint)
            parts.begin_episode(10001)
            result = parts.policy.run_episode(parts.simulator, task, 10001)
        assert result.task == CUBE_TASK, name
        assert set(reads) <= HONEST_REASONS, f"{name} read {dict(reads)}"
