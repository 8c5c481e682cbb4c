"""A checkpoint is the files it was trained with, through the real `foci eval`: every file of
its folder (policy.json and each model file included) is checked against the digests its
record holds, the record against the digest its DONE marker holds, and DONE names only the
checkpoint's own files; a Foci policy folder without the pipeline's record is checked by its
own manifest (which model file is which kind, each file's digest). Each refusal is one line
naming the file, before a model loads and before anything is written.

The Foci checkpoints are real and tiny (two interaction models trained for a few steps on
synthetic scenes); the run-folder cases use `tests.toy_play` (see tests/test_run_folders.py).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from foci_core.recipes.recipe import build_recipe
from foci_core.running.checkpoints import MARKER, RECORD, mark_done, write_record
from tests.conftest import foci_here
from tests.test_run_folders import RECIPE, one_line, recipe_file, rows, trained

SMALL_MODEL = {
    "width": 32,
    "heads": 2,
    "num_points": 128,
    "pointcloud_encoder": {"name": "pointnet2", "params": {"group_size": 16}},
    "text_encoder": {"name": "hash"},
    "goal_head": {"name": "gmm", "params": {"hidden": 32}},
}
FOCI_RECIPE = {
    "name": "foci-files",
    "tasks": ["stack-cube"],
    "policy": {"type": "foci"},
    "text_encoder": {"type": "hash"},
    "evaluation": {"episodes": 1, "runs": 1, "plot_episodes": [], "video_episodes": []},
    "executor": {"type": "serial"},
}
_TRAINED: dict[str, Path] = {}


def _foci_models(tmp_path_factory) -> Path:
    """A Foci policy folder as `FociPolicy.train_tasks` leaves it: models/goi, models/ooi and
    the manifest (trained once per session, copied for each test)."""
    if "foci" not in _TRAINED:
        from foci_policies.manifest import write_manifest
        from foci_policies.model import synthetic
        from foci_policies.model.training import train_interactions

        folder = tmp_path_factory.mktemp("foci-models")
        samples = synthetic.grasp_from_above(2, 2, seed=0, points=128) + synthetic.place_on_top(
            2, 2, seed=1, points=128
        )
        paths = train_interactions(
            samples,
            SMALL_MODEL,
            {"steps": 3, "lr": 1e-3, "threads": 1, "seed": 0},
            folder / "models",
            show_progress=False,
        )
        write_manifest(folder, {"tasks": ["stack-cube"], "policy": "foci", "horizon": 3, "samples": 8}, paths)
        _TRAINED["foci"] = folder
    return _TRAINED["foci"]


@pytest.fixture
def foci_folder(play, tmp_path, tmp_path_factory) -> Path:
    folder = tmp_path / "policy"
    shutil.copytree(_foci_models(tmp_path_factory), folder)
    return folder


def _edit_manifest(folder: Path, change) -> None:
    path = folder / "policy.json"
    manifest = json.loads(path.read_text())
    change(manifest)
    path.write_text(json.dumps(manifest))


def _foci_eval(tmp_path: Path, checkpoint: Path, recipe: Path | None = None):
    recipe = recipe or recipe_file(tmp_path, **{k: v for k, v in FOCI_RECIPE.items()})
    return foci_here("eval", recipe, "-c", checkpoint, "--out", tmp_path / "e")


def _swap(a: Path, b: Path) -> None:
    a.rename(a.with_name("swapping"))
    b.rename(a)
    a.with_name("swapping").rename(b)


# ---------------------------------------------------------------------------- with the record


def test_policy_json_and_every_model_file_are_in_the_record(play, foci_folder, tmp_path):
    """The brief's case: policy.json edited (still valid JSON) beside a checkpoint.json left
    alone; then a model file changed, then the GOI and OOI models swapped."""
    recipe = build_recipe(FOCI_RECIPE, "<test>", registry=play)
    write_record(foci_folder, recipe, ["stack-cube"], tmp_path)
    mark_done(foci_folder, foci_folder)
    recorded = json.loads((foci_folder / RECORD).read_text())["files"]
    assert {"policy.json", "models/goi/model.pt", "models/ooi/model.pt"} <= set(recorded)
    pristine = tmp_path / "pristine"
    shutil.copytree(foci_folder, pristine)
    for damage, expected in (
        (
            lambda f: _edit_manifest(f, lambda m: m.update(horizon=5)),
            "policy.json is not the file it was trained with (its content differs",
        ),
        (
            lambda f: (f / "models/goi/model.pt").write_bytes((f / "models/goi/model.pt").read_bytes()[:-8] + bytes(8)),
            "models/goi/model.pt is not the file it was trained with (its content differs",
        ),
        (
            lambda f: _swap(f / "models/goi/model.pt", f / "models/ooi/model.pt"),
            "models/goi/model.pt is not the file it was trained with (it holds what models/ooi/model.pt held",
        ),
    ):
        shutil.rmtree(foci_folder)
        shutil.copytree(pristine, foci_folder)
        damage(foci_folder)
        result = _foci_eval(tmp_path, foci_folder)
        assert result.returncode == 2, result.stdout + result.stderr
        line = one_line(result)
        assert f"checkpoint {foci_folder}: {expected}" in line, line
        assert not (tmp_path / "e").exists()


def test_the_record_itself_is_checked_by_done(play, tmp_path):
    """checkpoint.json removed, or edited so that it lists no files (valid JSON), is found by
    the record digest DONE holds; a checkpoint marked done before markers held it still loads."""
    recipe = recipe_file(tmp_path)
    run = trained(tmp_path / "run", play)
    folder = run / "checkpoints" / "stack-cube"
    done = (folder / MARKER).read_text()
    assert done.splitlines()[0] == "." and done.splitlines()[1].startswith(f"{RECORD} sha256 ")
    record = (folder / RECORD).read_text()

    (folder / RECORD).unlink()
    result = foci_here("eval", recipe, "-c", run, "--out", tmp_path / "e")
    assert result.returncode == 2
    assert f"checkpoint {folder}: {RECORD} is missing, and the checkpoint was marked done with it" in one_line(result)

    (folder / RECORD).write_text(json.dumps({k: v for k, v in json.loads(record).items() if k != "files"}))
    result = foci_here("eval", recipe, "-c", run, "--out", tmp_path / "e")
    assert result.returncode == 2
    assert f"checkpoint {folder}: {RECORD} is not the record it was marked done with" in one_line(result)
    assert not (tmp_path / "e").exists()

    (folder / RECORD).write_text(record)
    (folder / MARKER).write_text(".\n")  # a marker written before markers held the record's digest
    result = foci_here("eval", recipe, "-c", run, "--out", tmp_path / "e")
    assert result.returncode == 0, result.stderr
    assert len(rows(tmp_path / "e" / "results.jsonl")) == 3


def test_done_naming_another_checkpoint_is_refused(play, tmp_path):
    """DONE copied from (or edited to name) another run's checkpoint would load that run's
    model while this folder's files were verified."""
    run_a, run_b = trained(tmp_path / "runA", play, (0, 1)), trained(tmp_path / "runB", play, (0, 2))
    folder = run_a / "checkpoints" / "stack-cube"
    (folder / MARKER).write_text(
        str(run_b / "checkpoints" / "stack-cube") + "\n" + (folder / MARKER).read_text().splitlines()[1] + "\n"
    )
    result = foci_here("eval", recipe_file(tmp_path), "-c", run_a, "--out", tmp_path / "e")
    assert result.returncode == 2
    line = one_line(result)
    assert f"{folder / MARKER} names {run_b / 'checkpoints' / 'stack-cube'}, not this checkpoint's own files" in line
    assert not (tmp_path / "e").exists()


def test_a_recorded_file_is_checked_wherever_it_lies(play, tmp_path):
    """A recorded file in a sub-folder that an evaluation was later written into (so it looks
    like an evaluation's folder) is still checked as itself: found, and refused when changed."""
    recipe = recipe_file(tmp_path)
    run = trained(tmp_path / "run", play, extra={"part.json": '{"part": 1}'})
    folder = run / "checkpoints" / "stack-cube"
    (folder / "parts").mkdir()
    (folder / "part.json").rename(folder / "parts" / "part.json")  # the policy keeps a part in a sub-folder
    write_record(folder, build_recipe(json.loads(json.dumps(RECIPE)), "<t>", registry=play), ["stack-cube"], run)
    mark_done(folder, folder)
    assert "parts/part.json" in json.loads((folder / RECORD).read_text())["files"]
    first = foci_here("eval", recipe, "-c", run, "--out", folder / "parts")
    assert first.returncode == 0, first.stderr
    again = foci_here("eval", recipe, "-c", run, "--out", tmp_path / "e")
    assert again.returncode == 0, again.stderr  # not "parts/part.json is missing"
    (folder / "parts" / "part.json").write_text('{"part": 2}')
    changed = foci_here("eval", recipe, "-c", run, "--out", tmp_path / "e2")
    assert changed.returncode == 2
    assert "parts/part.json is not the file it was trained with (its content differs" in one_line(changed)


# ---------------------------------------------------------------------------- a policy folder alone


@pytest.mark.parametrize(
    "damage, expected",
    [
        (
            lambda f: _edit_manifest(f, lambda m: m["models"].update(GOI=m["models"]["OOI"])),
            "the GOI model models/ooi/model.pt is not the one trained with this manifest (it holds the OOI model",
        ),
        (
            lambda f: shutil.copy(f / "models/ooi/model.pt", f / "models/goi/model.pt"),
            "the GOI model models/goi/model.pt is not the one trained with this manifest (it holds the OOI model",
        ),
        (
            lambda f: _swap(f / "models/goi/model.pt", f / "models/ooi/model.pt"),
            "the GOI model models/goi/model.pt is not the one trained with this manifest (it holds the OOI model",
        ),
        (
            lambda f: _edit_manifest(f, lambda m: m["models"].update(GOI="../elsewhere/models/goi/model.pt")),
            "'models.GOI' names ../elsewhere/models/goi/model.pt, outside the checkpoint's own folder",
        ),
        (lambda f: _edit_manifest(f, lambda m: m.update(models=["models/goi/model.pt"])), "'models' is list"),
        (lambda f: _edit_manifest(f, lambda m: m.pop("models")), "'models' is NoneType"),
        (lambda f: _edit_manifest(f, lambda m: m["models"].update(XOI="x.pt")), "a model of kind 'XOI'"),
        (lambda f: (f / "models/ooi/model.pt").unlink(), "the OOI model models/ooi/model.pt is missing"),
        (
            lambda f: _edit_manifest(f, lambda m: m.update(push_goals={"stack-cube": {"0": {"direction": "up"}}})),
            "'push_goals.stack-cube.0' is {'direction': 'up'}, expected {direction: [x, y, z], reach: metres}",
        ),
        (lambda f: (f / "policy.json").write_text("[1, 2]"), "a JSON list, expected an object"),
        (lambda f: (f / "policy.json").write_text('{"models": '), "not readable JSON (JSONDecodeError)"),
        # a manifest from before manifests held digests: the models' own kinds still tell
        (
            lambda f: _edit_manifest(
                f,
                lambda m: [
                    m.pop("model_digests"),
                    m.update(models={"GOI": m["models"]["OOI"], "OOI": m["models"]["GOI"]}),
                ],
            ),
            "'models.GOI' names model.pt in",
        ),
    ],
)
def test_a_foci_manifest_is_checked_before_a_model_loads(foci_folder, tmp_path, damage, expected):
    damage(foci_folder)
    result = _foci_eval(tmp_path, foci_folder)
    assert result.returncode == 2, result.stdout + result.stderr
    line = one_line(result)
    assert f"{foci_folder / 'policy.json'}: " in line and expected in line, line
    assert "fault of that plugin" not in line
    assert not (tmp_path / "e" / "results.jsonl").exists()


def test_a_whole_foci_policy_folder_loads(foci_folder):
    """The checks refuse only what is damaged: the folder as trained loads, each model its kind."""
    from foci_policies.foci import FociPolicy

    policy = FociPolicy()
    policy.load(foci_folder)
    assert {k: p.kind.value for k, p in policy.predictors.items()} == {"GOI": "GOI", "OOI": "OOI"}
