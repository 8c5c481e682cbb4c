"""The `segments` stage is the data flow into training: it records the segments the policy learns
the demos by (segments/<task>.json), and the `train` stage gives the policy that record's
segments, so an edited record is what the policy learns by (and a checkpoint of the old one is
trained again), a record whose segments do not fit the task or its demos is refused in one line
naming the file, and a damaged record, or one made with other settings, is made again (toy
registry: the toy-keys policy trains without a simulator)."""

from __future__ import annotations

import json

import pytest
from rich.console import Console

import foci_core.plugins.registry as registry_module
from foci_core import hookimpl
from foci_core.data.demofile import write_demos
from foci_core.errors import FociError
from foci_core.parts.config import PolicyConfig
from foci_core.parts.interfaces import Policy
from foci_core.plugins.registry import load_registry
from foci_core.recipes.recipe import build_recipe
from foci_core.running.pipeline import Pipeline
from foci_core.types import EpisodeFailure, EpisodeResult
from tests import toy_plugins
from tests.test_checkpoints import _framed
from tests.test_demofile import ENV, _demo

RECIPE = dict(toy_plugins.TOY_RECIPE, policy="toy-keys")
KEYS = "keys.json"


class KeysPolicy(Policy):
    """Learns the TCP position at each segment's start (toy): its checkpoint shows which
    segments it learnt by."""

    config_class = PolicyConfig
    uses = ("segmenter",)

    def connect(self, *, segmenter):
        self.segmenter = segmenter

    def segment(self, demos, task):
        return {d.seed: self.segmenter.segment(d, task) for d in demos}

    def train(self, demos, task, out_dir, progress=None, segments=None):
        starts = {str(d.seed): [s.t_start for s in segments[d.seed]] for d in demos}
        (out_dir / KEYS).write_text(json.dumps(starts))
        return out_dir

    def load(self, checkpoint):
        pass

    def run_episode(self, simulator, task, seed):
        return EpisodeResult(task.name, seed, False, EpisodeFailure.EXECUTION, "the toy does not act")


class _KeysPlugin:
    @hookimpl
    def foci_register_policy(self, register):
        register("toy-keys", KeysPolicy, config=PolicyConfig)


@pytest.fixture
def registry(monkeypatch):
    monkeypatch.setenv("FOCI_DISABLE_PLUGIN_AUTOLOAD", "1")
    reg = load_registry(extra_plugins=[toy_plugins, _KeysPlugin()])
    monkeypatch.setattr(registry_module, "_CACHED", reg)
    return reg


@pytest.fixture
def run(tmp_path):
    folder = tmp_path / "run"
    demos = [_framed(_demo(s)) for s in (0, 1)]  # toy-stack demos with camera frames
    write_demos(folder / "demos" / "toy-stack.h5", demos, env_info=ENV, versions={})
    return folder


def pipeline(registry, run, console=None, recipe=RECIPE):
    built = build_recipe(recipe, "<test>", registry=registry)
    return Pipeline(built, run, console=console or Console(quiet=True), registry=registry)


def learnt(run) -> dict:
    return json.loads((run / "checkpoints" / "toy-stack" / KEYS).read_text())


def test_training_learns_by_the_segments_stages_record_edited_or_not(registry, run):
    pipeline(registry, run).run(["segments", "train"])
    record_path = run / "segments" / "toy-stack.json"
    record = json.loads(record_path.read_text())
    # the window segmenter (10 frames): each segment starts 10 frames before its subtask's end
    assert learnt(run) == {str(d["seed"]): [s["t_start"] for s in d["segments"]] for d in record["demos"]}
    assert [s["t_start"] for s in record["demos"][0]["segments"]] == [0, 15]
    record["demos"][0]["segments"][1]["t_start"] = 12  # edited by hand: a longer insertion
    record_path.write_text(json.dumps(record))
    said = Console(record=True, width=400)
    pipeline(registry, run, said).run(["segments", "train"])
    assert "made from other segments" in said.export_text()  # the checkpoint of the old record goes
    assert learnt(run)["0"] == [0, 12]
    assert json.loads(record_path.read_text())["demos"][0]["segments"][1]["t_start"] == 12  # kept, not made again


@pytest.mark.parametrize(
    ("edit", "said"),
    [
        (lambda d: d[0]["segments"][1].update(t_start=99), "demo seed 0, subtask 1: [99, 25] is not an interval"),
        (lambda d: d[1]["segments"].pop(), "demo seed 1 has 1 segments; task 'toy-stack' has 2 subtasks"),
        (lambda d: d[0]["segments"][0].update(target="base"), "demo seed 0, subtask 0: names subtask 0 (GOI, gripper"),
        (lambda d: d[1].update(seed=7), "demos[1] names seed 7, which is not a demo of the file's demos"),
        (lambda d: d[0]["segments"][0].update(t_goal=9.5), "demo seed 0, subtask 0: not a segment"),
    ],
)
def test_a_record_whose_segments_do_not_fit_is_refused_naming_the_file(registry, run, edit, said):
    pipeline(registry, run).run(["segments"])
    record_path = run / "segments" / "toy-stack.json"
    record = json.loads(record_path.read_text())
    edit(record["demos"])
    record_path.write_text(json.dumps(record))
    with pytest.raises(FociError) as caught:
        pipeline(registry, run).run(["train"])
    message = str(caught.value)
    assert "\n" not in message and f"{record_path}: " in message and said in message, message
    assert "run the 'segments' stage with --fresh" in message
    assert not (run / "checkpoints" / "toy-stack" / KEYS).exists()


def test_a_record_made_with_other_settings_is_made_again(registry, run):
    pipeline(registry, run).run(["segments"])
    record_path = run / "segments" / "toy-stack.json"
    record = json.loads(record_path.read_text())
    older = {**record, "made_with": {**record["made_with"], "segmenter": {"type": "window", "frames": 5}}}
    record_path.write_text(json.dumps(older))
    said = Console(record=True, width=400)
    pipeline(registry, run, said).run(["segments"])
    assert f"{record_path} was made with other settings; making it again" in said.export_text()
    assert json.loads(record_path.read_text()) == record


def test_training_without_the_segments_stage_makes_its_record_first(registry, run):
    pipeline(registry, run).run(["train"])
    record = json.loads((run / "segments" / "toy-stack.json").read_text())
    assert learnt(run) == {str(d["seed"]): [s["t_start"] for s in d["segments"]] for d in record["demos"]}


def test_a_damaged_stage_record_is_made_again_not_a_traceback(registry, run):
    """segments/<task>.json is Foci's own record: damaged (not a JSON object naming its demos),
    it is made again (said in one line), never read as if whole."""
    pipeline(registry, run).run(["segments"])
    record = run / "segments" / "toy-stack.json"
    whole = json.loads(record.read_text())
    for damage in ("{not json", "[1, 2]", '{"made_from": 5}'):
        record.write_text(damage)
        said = Console(record=True, width=400)
        pipeline(registry, run, said).run(["segments"])
        text = said.export_text()
        assert f"{record} is damaged" in text and "making it again" in text, text
        assert json.loads(record.read_text())["demos"] == whole["demos"]
