"""A checkpoint knows its task, model settings and run: the pipeline's train stage records them,
evaluation refuses a mismatch in one line, and references are relative, so a moved run folder
still works (toy registry: the toy-mean policy trains without a simulator)."""

from __future__ import annotations

import dataclasses
import json
import shutil

import numpy as np
import pytest
import yaml
from pydantic import Field
from rich.console import Console
from typer.testing import CliRunner

import foci_core.plugins.registry as registry_module
from foci_core import hookimpl
from foci_core.data.demofile import write_demos
from foci_core.errors import FociError
from foci_core.parts.config import PolicyConfig
from foci_core.parts.interfaces import Policy
from foci_core.plugins.registry import load_registry
from foci_core.recipes.recipe import build_recipe
from foci_core.running.checkpoints import MARKER, RECORD, check_checkpoint, resolve_marker
from foci_core.running.pipeline import Pipeline
from foci_core.types import CameraFrame, EpisodeFailure, EpisodeResult
from tests import toy_plugins
from tests.test_demofile import ENV, _demo
from tests.toy_plugins import TOY_RECIPE, TOY_TASK

OTHER_TASK = dataclasses.replace(TOY_TASK, name="toy-other")
RECIPE = dict(TOY_RECIPE, policy={"type": "toy-mean", "width": 4})


class ToyMeanConfig(PolicyConfig):
    evaluation_settings = ("attempts",)

    width: int = Field(4, ge=1, description="a model setting: fixed by the checkpoint")
    attempts: int = Field(1, ge=1, description="an evaluation setting: free at evaluation")


class ToyMeanPolicy(Policy):
    """Remembers the mean final TCP position of its demos (toy; trains without a simulator)."""

    config_class = ToyMeanConfig

    def __init__(self, config):
        super().__init__(config)
        self.mean = None

    def run_episode(self, simulator, task, seed):
        return EpisodeResult(task.name, seed, False, EpisodeFailure.EXECUTION, "the toy does not act")

    def train(self, demos, task, out_dir, progress=None):
        mean = np.mean([d.tcp_poses.translation[-1] for d in demos], axis=0)
        (out_dir / "mean.json").write_text(json.dumps({"task": task.name, "mean": mean.tolist()}))
        return out_dir

    def load(self, checkpoint):
        self.mean = json.loads((checkpoint / "mean.json").read_text())["mean"]


class _MorePlugins:
    @hookimpl
    def foci_register_task(self, register):
        register(OTHER_TASK, simulator="toy-sim")

    @hookimpl
    def foci_register_policy(self, register):
        register("toy-mean", ToyMeanPolicy, config=ToyMeanConfig)


@pytest.fixture
def registry(monkeypatch):
    monkeypatch.setenv("FOCI_DISABLE_PLUGIN_AUTOLOAD", "1")
    reg = load_registry(extra_plugins=[toy_plugins, _MorePlugins()])
    monkeypatch.setattr(registry_module, "_CACHED", reg)
    return reg


def _framed(demo):
    """The demo with a camera frame at each observation (what the recipe's grounding reads)."""

    def framed(obs):
        points = np.vstack([c for c in obs.clouds.values()])
        frame = CameraFrame(points, None, np.zeros((len(points), 2), np.int32), obs.camera)
        return dataclasses.replace(obs, frame=frame)

    return dataclasses.replace(
        demo, task="toy-stack", observations={t: framed(o) for t, o in demo.observations.items()}
    )


def trained_run(tmp_path, registry, name="run"):
    recipe = build_recipe(RECIPE, "<test>", registry=registry)
    run = tmp_path / name
    demos = [_framed(_demo(s)) for s in (0, 1)]
    write_demos(run / "demos" / "toy-stack.h5", demos, env_info=ENV, versions={})
    Pipeline(recipe, run, console=Console(quiet=True), registry=registry).run(["train"])
    return recipe, run


def test_train_records_task_model_settings_and_a_relative_marker(tmp_path, registry):
    recipe, run = trained_run(tmp_path, registry)
    folder = run / "checkpoints" / "toy-stack"
    record = json.loads((folder / RECORD).read_text())
    assert record["tasks"] == ["toy-stack"] and record["policy"] == "toy-mean"
    assert record["model"]["policy"] == {"type": "toy-mean", "width": 4}  # `attempts` is an evaluation setting
    assert record["run"]["recipe"] == "toy" and record["run"]["folder"] == "run"
    assert record["run"]["demos"]["count"] == 1
    assert (folder / MARKER).read_text().splitlines()[0] == "."
    assert str(tmp_path) not in (folder / MARKER).read_text()


def test_a_checkpoint_made_from_other_demos_is_trained_again(tmp_path, registry):
    recipe, run = trained_run(tmp_path, registry)
    mean = json.loads((run / "checkpoints" / "toy-stack" / "mean.json").read_text())["mean"]
    Pipeline(recipe, run, console=Console(quiet=True), registry=registry).run(["train"])  # the same demos: kept
    assert json.loads((run / "checkpoints" / "toy-stack" / "mean.json").read_text())["mean"] == mean
    # the same demos recorded again, in another wall time: the file's bytes differ, its content does not
    again = [dataclasses.replace(_framed(_demo(s)), meta={**_demo(s).meta, "seconds": 99.0}) for s in (0, 1)]
    (run / "demos" / "toy-stack.h5").unlink()
    write_demos(run / "demos" / "toy-stack.h5", again, env_info=ENV, versions={})
    said = Console(record=True, width=300)
    Pipeline(recipe, run, console=said, registry=registry).run(["train"])
    assert "made from other demos" not in said.export_text()
    # the demos recorded again (other seeds): the checkpoint is not theirs, and is made again
    demos = [_framed(_demo(s)) for s in (2, 3)]
    (run / "demos" / "toy-stack.h5").unlink()
    write_demos(run / "demos" / "toy-stack.h5", demos, env_info=ENV, versions={})
    said = Console(record=True, width=300)
    Pipeline(recipe, run, console=said, registry=registry).run(["train"])
    assert "made from other demos" in said.export_text()
    retrained = json.loads((run / "checkpoints" / "toy-stack" / "mean.json").read_text())["mean"]
    assert retrained != mean and np.allclose(retrained, np.mean([d.tcp_poses.translation[-1] for d in demos], axis=0))


def test_demos_recorded_in_other_object_frames_are_refused_for_training(tmp_path, registry):
    from foci_core.running.collect import FRAMES_KEY, stale_frames

    framed = dataclasses.replace(TOY_TASK, frames={"cube": "centre"})
    demo = dataclasses.replace(_demo(0), task="toy-stack")
    assert "recorded with the object frames none" in stale_frames([demo], framed)  # from before frames were kept
    assert stale_frames([dataclasses.replace(demo, meta={**demo.meta, FRAMES_KEY: {"cube": "centre"}})], framed) is None
    assert stale_frames([demo], TOY_TASK) is None  # no frames then, none now
    recipe = build_recipe(RECIPE, "<test>", registry=registry)
    run = tmp_path / "run"
    write_demos(run / "demos" / "toy-stack.h5", [demo], env_info=ENV, versions={})
    pipeline = Pipeline(recipe, run, console=Console(quiet=True), registry=registry)
    with pytest.raises(FociError, match="object frames none, and task 'toy-stack' now has"):
        pipeline.training_demos(framed)


def test_a_moved_run_folder_still_evaluates_its_checkpoint(tmp_path, registry):
    recipe, run = trained_run(tmp_path, registry)
    moved = tmp_path / "elsewhere" / "copied"
    moved.parent.mkdir()
    shutil.copytree(run, moved)
    shutil.rmtree(run)
    pipeline = Pipeline(recipe, moved, console=Console(quiet=True), registry=registry)
    path = pipeline.trained_checkpoint(TOY_TASK)
    assert path.resolve() == (moved / "checkpoints" / "toy-stack").resolve()
    policy = pipeline.parts.policy
    policy.load(path)
    assert len(policy.mean) == 3
    # a marker of an older run names where the run used to be: the folder it is in wins
    (moved / "checkpoints" / "toy-stack" / MARKER).write_text(str(run / "checkpoints" / "toy-stack") + "\n")
    assert resolve_marker(moved / "checkpoints" / "toy-stack") == moved / "checkpoints" / "toy-stack"


def test_another_task_or_other_model_settings_are_refused(tmp_path, registry):
    recipe, run = trained_run(tmp_path, registry)
    folder = run / "checkpoints" / "toy-stack"
    check_checkpoint(folder, recipe, "toy-stack")
    # evaluation settings may change
    check_checkpoint(folder, build_recipe(RECIPE, "<t>", ["policy.attempts=5"], registry=registry), "toy-stack")
    with pytest.raises(FociError, match=r"trained on task 'toy-stack'; the recipe evaluates it on 'toy-other'"):
        check_checkpoint(folder, recipe, "toy-other")
    wider = build_recipe(RECIPE, "<t>", ["policy.width=8"], registry=registry)
    with pytest.raises(FociError, match=r"trained with policy\.width=4, the recipe says 8") as info:
        check_checkpoint(folder, wider, "toy-stack")
    assert "\n" not in str(info.value)
    other_encoder = build_recipe(RECIPE, "<t>", ["text_encoder.dim=3"], registry=registry)
    with pytest.raises(FociError, match=r"text_encoder\.dim=8, the recipe says 3"):
        check_checkpoint(folder, other_encoder, "toy-stack")


def test_a_setting_added_since_training_is_refused_only_off_its_default(tmp_path, registry):
    """A checkpoint whose record predates a setting (here `width`, whose default is 4) loads with
    the setting at its default, which does what the code did before it existed; set otherwise,
    it is refused."""
    recipe, run = trained_run(tmp_path, registry)
    folder = run / "checkpoints" / "toy-stack"
    record = json.loads((folder / RECORD).read_text())
    del record["model"]["policy"]["width"]
    (folder / RECORD).write_text(json.dumps(record))
    (folder / MARKER).write_text(".\n")  # as old as its record: a marker without the record's digest
    check_checkpoint(folder, recipe, "toy-stack")
    with pytest.raises(FociError, match=r"trained with policy\.width=None, the recipe says 8"):
        check_checkpoint(folder, build_recipe(RECIPE, "<t>", ["policy.width=8"], registry=registry), "toy-stack")


@pytest.mark.parametrize(
    "change, expected",
    [
        ({"tasks": ["toy-other"]}, "trained on task 'toy-stack'; the recipe evaluates it on 'toy-other'"),
        ({"policy": {"type": "toy-mean", "width": 16}}, "trained with policy.width=4, the recipe says 16"),
    ],
)
def test_foci_eval_refuses_before_writing_anything(tmp_path, registry, change, expected):
    from foci_cli.app import app

    _, run = trained_run(tmp_path, registry)
    path = tmp_path / "eval.yaml"
    path.write_text(yaml.safe_dump(dict(RECIPE, **change)))
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    result = CliRunner().invoke(
        app,
        ["eval", str(path), "--checkpoint", str(run / "checkpoints" / "toy-stack"), "--out", str(tmp_path / "eval")],
    )
    assert result.exit_code == 2, result.output
    assert result.stderr.count("\n") == 1 and expected in result.stderr
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before


def test_one_task_failing_does_not_stop_the_others(tmp_path, registry):
    """A task whose stage fails is reported with its reason; the other tasks go on."""
    from foci_core.results.summary import summarise
    from foci_core.running.pipeline import FAILED_FILE

    recipe = build_recipe(dict(RECIPE, tasks=["toy-stack", "toy-other"]), "<test>", registry=registry)
    run = tmp_path / "run"
    demos = [_framed(_demo(s)) for s in (0, 1)]
    write_demos(run / "demos" / "toy-stack.h5", demos, env_info=ENV, versions={})
    (run / "demos" / "toy-other.h5").write_bytes(b"not an HDF5 file")  # a broken demo file fails one task
    pipeline = Pipeline(recipe, run, console=Console(quiet=True), registry=registry)
    pipeline.run(["train"])
    assert (run / "checkpoints" / "toy-stack" / MARKER).is_file()
    failed = json.loads((run / FAILED_FILE).read_text())
    assert list(failed) == ["toy-other"] and failed["toy-other"].startswith("train: ")
    assert [t.name for t in pipeline.tasks()] == ["toy-stack"]
    summary = summarise([], recipe, failed=pipeline.failed_tasks())
    assert (
        summary["tasks"]["toy-other"]["failed"].startswith("train:") and "failed" not in summary["tasks"]["toy-stack"]
    )
