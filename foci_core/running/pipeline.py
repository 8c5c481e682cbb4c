"""The pipeline that joins the parts: collect demos, segment, train, evaluate, report.

Each stage writes its outputs into the run folder as it produces them; a stage whose outputs are
there already is reused (unless `fresh`), so an interrupted run resumes where it stopped.

    <run>/recipe.yaml, versions.json
    <run>/demos/<task>.h5                       (shared between ablation variants)
    <run>/segments/<task>.json
    <run>/checkpoints/<task>/                   (whatever the policy writes)
    <run>/seeds.json                            (the evaluation's seed list)
    <run>/results.jsonl                          (one line per episode, appended as it ends)
    <run>/warmups.jsonl                          (each evaluation worker's simulator warm-up)
    <run>/results.json, report.md, success.png

Evaluation runs on the executor the recipe names (`executor: serial | local | ray`, see
foci_core.running.executors and foci_core.running.evaluation).
"""

from __future__ import annotations

import contextlib
import json
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.text import Text

from foci_core.cli.console import progress_bar
from foci_core.data.demo_digest import content_digest
from foci_core.data.demofile import read_demos
from foci_core.errors import DataFileError, FociError, MissingStageError
from foci_core.files import read_json_object
from foci_core.geometry.relative_motion import read_segments, segments_digest
from foci_core.parts.grounding import frames_missing
from foci_core.parts.privileged import guard_demo
from foci_core.plugins.registry import Registry, get_registry
from foci_core.recipes.recipe import Recipe
from foci_core.results.report import write_report
from foci_core.results.summary import summarise
from foci_core.running import interrupts
from foci_core.running.built_parts import Parts
from foci_core.running.checkpoints import (
    MARKER,
    check_checkpoint,
    finish_training,
    mark_done,
    resolve_marker,
    start_training,
)
from foci_core.running.collect import collect_to_file, stale_frames
from foci_core.running.episode_rows import SeedList, check_rows, read_rows
from foci_core.running.evaluation import (
    FolderEvaluation,
    _loads,
    check_same_checkpoints,
    evaluate_folders,
    read_warmups,
)
from foci_core.running.runfolder import holds_results, prepare_run_dir, released_after, write_json
from foci_core.running.training_pool import train_elsewhere, training_workers
from foci_core.types import Demo, TaskSpec

STAGES = ("demos", "segments", "train", "evaluate", "report")
SEGMENTS_FORMAT = "foci-segments"
# The settings a segments record is made with: what the policy perceives the demos by, and cuts them with
SEGMENTED_WITH = ("grounding", "pose_estimator", "segmenter", "policy")
FAILED_FILE = "failed_tasks.json"  # tasks that failed a stage, and why: the others went on
MULTITASK_DIR = "all-tasks"  # checkpoints/<this>/: the one model of a multi-task policy


@dataclass
class Pipeline:
    recipe: Recipe
    run_dir: Path
    fresh: bool = False
    # None: the defaults, set in __post_init__ (so the attributes are never None after it)
    demos_dir: Path = None  # type: ignore[assignment]  # shared demos (ablation); default <run>/demos
    console: Console = field(default_factory=Console)
    registry: Registry = None  # type: ignore[assignment]  # default: the installed plugins'

    def __post_init__(self) -> None:
        self.registry = self.registry or get_registry()
        self.parts = Parts(self.recipe, self.registry)
        self.demos_dir = self.demos_dir or self.run_dir / "demos"
        self._segmented: set[str] = set()  # tasks whose segments record this run made
        self._trained: set[str] = set()  # tasks whose checkpoint this run trained (here or in a worker)

    # ------------------------------------------------------------------ helpers
    def tasks(self) -> list[TaskSpec]:
        """The recipe's tasks, less those that failed a stage of this run (`failed_tasks`)."""
        failed = self.failed_tasks()
        return [self.registry.task(name).spec for name in self.recipe.model.tasks if name not in failed]

    def failed_tasks(self) -> dict[str, str]:
        """Task -> why it failed (stage and one-line reason), as recorded in failed_tasks.json."""
        path = self.run_dir / FAILED_FILE
        try:
            data = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}
        except (OSError, ValueError):
            return {}
        return {str(k): str(v) for k, v in data.items()} if isinstance(data, dict) else {}

    @contextlib.contextmanager
    def _task_stage(self, task: TaskSpec, stage: str) -> Iterator[None]:
        """One task's part of a stage: a FociError fails that task alone (recorded, reported in
        the table with its reason) and the other tasks go on."""

        interrupts.raise_if_interrupted()  # a Ctrl-C a destructor swallowed stops before the next task
        try:
            yield
        except MissingStageError:
            raise  # an earlier stage was not run: the user's order, not this task's fault
        except FociError as exc:
            failed = {**self.failed_tasks(), task.name: f"{stage}: {exc}"}
            write_json(self.run_dir / FAILED_FILE, failed)
            if not self.tasks():  # nothing left to go on with: the run itself failed
                raise FociError(f"every task failed; {task.name} in the {stage} stage: {exc}") from exc
            self._say(f"task {task.name} failed in the {stage} stage, the others go on: {exc}", "red")

    def demo_file(self, task: TaskSpec) -> Path:
        return self.demos_dir / f"{task.name}.h5"

    def load_demos(self, task: TaskSpec) -> list[Demo]:
        path = self.demo_file(task)
        if not path.exists():
            raise MissingStageError(f"no demos for task '{task.name}' at {path}: run the 'demos' stage first")

        return read_demos(path)

    def demos_digest(self, task: TaskSpec) -> str:
        """What the task's demo file holds, in short (`demofile.content_digest`): segments and
        checkpoints made from other demos are made again, not reused."""

        return content_digest(self.demo_file(task))

    def _file_digest(self, task: TaskSpec) -> str:
        # what records written before content digests name: the file's bytes
        from hashlib import sha256

        return sha256(self.demo_file(task).read_bytes()).hexdigest()[:16]

    def _made_from(self, tasks: list[TaskSpec]) -> dict[str, str]:
        return {t.name: self.demos_digest(t) for t in tasks}

    def _made_from_other_demos(self, record: Path, task: TaskSpec, what: str) -> bool:
        """Whether the JSON `record` names demos other than the task's file holds now (a record
        from before demos were recorded in it names none, and is kept)."""

        if not record.is_file():
            return False
        data = read_json_object(record)
        if data is None or not isinstance(data.get("made_from") or {}, dict):  # damaged: made again
            self._say(
                f"{what} {task.name}: {record} is damaged (expected a JSON object naming its demos); making it again",
                "yellow",
            )
            return True
        made_from = (data.get("made_from") or {}).get(task.name)
        if made_from is None or made_from in (self.demos_digest(task), self._file_digest(task)):
            return False
        self._say(
            f"{what} {task.name}: made from other demos than {self.demo_file(task)} holds now; making it again",
            "yellow",
        )
        return True

    def training_demos(self, task: TaskSpec) -> list[Demo]:
        """The task's demos, refused when they were recorded in other object frames."""

        demos = self.load_demos(task)
        stale = stale_frames(demos, task)
        if stale is not None:
            raise DataFileError(
                f"{self.demo_file(task)}: {stale}; record the demos again (the 'demos' stage "
                "does, with --fresh or once the file is removed)"
            )
        return demos

    def _say(self, text: str, style: str = "") -> None:
        # Text, not markup: paths and names are printed as written, brackets and all
        self.console.print(Text(text, style=style), highlight=False, soft_wrap=True)

    # ------------------------------------------------------------------ stages
    def run(self, stages: Iterable[str] = STAGES) -> dict[str, Any]:
        stages = list(stages)
        unknown = [s for s in stages if s not in STAGES]
        if unknown:
            raise FociError(f"unknown stage(s) {unknown}; stages: {', '.join(STAGES)}")
        with released_after(self.run_dir):
            return self._run(stages)

    def _run(self, stages: list[str]) -> dict[str, Any]:
        prepare_run_dir(self.recipe, self.run_dir, fresh=self.fresh)
        (self.run_dir / FAILED_FILE).unlink(missing_ok=True)  # every task gets another go
        self._say(f"run folder: {self.run_dir}")
        results: dict[str, Any] = {}
        try:
            for stage in STAGES:
                if stage in stages:
                    started = time.perf_counter()
                    results[stage] = getattr(self, f"stage_{stage}")()
                    self._say(f"stage {stage} done in {time.perf_counter() - started:.1f} s", "green")
        finally:
            self.parts.close()
        return results

    def stage_demos(self) -> dict[str, str]:
        self.demos_dir.mkdir(parents=True, exist_ok=True)
        cfg = self.recipe.model.demos
        out: dict[str, str] = {}
        for task in self.tasks():
            with self._task_stage(task, "demos"):
                path = self.demo_file(task)
                out[task.name] = str(path)
                fresh = self.fresh
                if path.exists() and not fresh:
                    demos = self.load_demos(task)
                    stale = stale_frames(demos, task) or frames_missing(demos, self.parts.get("grounding"))
                    if stale is None:
                        self._say(f"demos for {task.name}: reusing {path}")
                        continue
                    self._say(f"demos for {task.name}: {path}: {stale}; recording them again", "yellow")
                    fresh = True
                attempts = cfg.count * cfg.max_attempts
                with progress_bar(self.console, transient=False) as progress:
                    bar = progress.add_task(f"demos {task.name}", total=cfg.count, status="")

                    def shown(collection, seed, bar=bar, progress=progress):
                        progress.update(
                            bar,
                            completed=collection.kept,
                            status=f"seed {seed}, {len(collection.failed_seeds)} expert failures",
                        )

                    # each finished demo is kept at once: an interrupted run resumes with the next seed
                    collect_to_file(
                        self.parts.demo_simulator(),
                        task,
                        path,
                        cfg.count,
                        cfg.seed,
                        attempts,
                        cfg.keep_failures,
                        shown,
                        fresh=fresh,
                        require_all=True,
                        settings={"simulator": self.recipe.demo_simulator_choice.to_dict()},
                    )
        return out

    def stage_segments(self) -> dict[str, Any]:
        summary: dict[str, Any] = {}
        for task in self.tasks():
            with self._task_stage(task, "segments"):
                summary[task.name] = self._segments(task)
        return summary

    def segments_file(self, task: TaskSpec) -> Path:
        return self.run_dir / "segments" / f"{task.name}.json"

    def learning_demos(self, task: TaskSpec) -> list[Demo]:
        """The task's demos as a policy learns from them: grounded by the recipe's grounding,
        their recorded object tracks behind the guard (a policy learns from what it perceives)."""
        demos = self.parts.grounded_demos(self.training_demos(task), task, str(self.demo_file(task)))
        return [guard_demo(d) for d in demos]

    def _segments(self, task: TaskSpec) -> dict[str, Any]:
        """The task's record in segments/<task>.json: the segments the policy learns the demos
        by (`Policy.segment`). Reused where it was made from the demos the file holds now with
        the recipe's settings (an edited record is kept: the policy learns by it), else made and
        written; made once in a run, `fresh` or not."""
        path = self.segments_file(task)
        made_with = json.loads(json.dumps({kind: self.recipe.parts[kind].to_dict() for kind in SEGMENTED_WITH}))
        if (
            path.exists()
            and (task.name in self._segmented or not self.fresh)
            and not self._made_from_other_demos(path, task, "segments of")
        ):
            record = json.loads(path.read_text(encoding="utf-8"))
            if record.get("made_with") == made_with:
                return record
            self._say(f"segments of {task.name}: {path} was made with other settings; making it again", "yellow")
        demos = self.learning_demos(task)  # before the policy: no demos, no policy built
        segments = self.parts.policy.segment(demos, task)
        record = {
            "format": SEGMENTS_FORMAT,
            "segmenter": self.recipe.parts["segmenter"].to_dict(),
            "made_with": made_with,
            "made_from": {task.name: self.demos_digest(task)},
            "demos": None
            if segments is None
            else [{"seed": seed, "segments": [s.to_dict() for s in segs]} for seed, segs in segments.items()],
        }
        path.parent.mkdir(parents=True, exist_ok=True)
        write_json(path, record)
        self._segmented.add(task.name)
        return record

    def _given_segments(self, task: TaskSpec, record: dict[str, Any], demos: list[Demo]) -> dict[str, Any]:
        """The keyword arguments that give `policy.train` the segments of `record` (the
        segments stage's, checked against `demos`); none for a policy that learns without."""
        segments = read_segments(self.segments_file(task), record, task, demos)
        return {} if segments is None else {"segments": segments}

    def checkpoint_dir(self, task: TaskSpec) -> Path:
        return self.run_dir / "checkpoints" / task.name

    def stage_train(self) -> dict[str, str]:
        policy = self.parts.policy
        if policy.multitask():
            return self._train_together(policy)
        failures = self._train_elsewhere()
        out: dict[str, str] = {}
        for task in self.tasks():
            with self._task_stage(task, "train"):
                if task.name in failures:
                    raise failures[task.name]
                out[task.name] = self.train_task(task)
        return out

    def train_task(self, task: TaskSpec) -> str:
        """Train `task`'s checkpoint, or reuse the one there (made from the same demos and
        segments); its path."""
        ckpt_dir = self.checkpoint_dir(task)
        record = self._segments(task)  # the demos are grounded for it only where it is made
        digest = segments_digest(record)
        if self._reusable(task, digest):
            path = str(resolve_marker(ckpt_dir))
            if task.name not in self._trained:
                self._say(f"training {task.name}: reusing {path}")
            return path
        started = time.perf_counter()
        demos = self.learning_demos(task)
        given = self._given_segments(task, record, demos)  # a record that does not fit: refused first
        start_training(ckpt_dir, self.run_dir, self.recipe, self._made_from([task]), self.fresh)
        path = self.parts.policy.train(demos, task, ckpt_dir, **given)
        finish_training(ckpt_dir, Path(path), started, self._made_from([task]), {task.name: digest})
        self._trained.add(task.name)
        return str(path)

    def _reusable(self, task: TaskSpec, digest: str) -> bool:
        """Whether the task's checkpoint there may be used: done, trained in this run or not
        `fresh`, and made from the demos and segments (`digest`) there now."""
        ckpt_dir = self.checkpoint_dir(task)
        return (
            (ckpt_dir / MARKER).exists()
            and (not self.fresh or task.name in self._trained)
            and not self._made_from_other_demos(ckpt_dir / "training.json", task, "training")
            and not self._trained_on_other_segments(ckpt_dir, {task.name: digest})
        )

    def _train_elsewhere(self) -> dict[str, FociError]:
        """Train the tasks that need it in a pool of worker processes where the executor allows
        more than one; what failed there, by task, to be recorded here."""
        section = self.recipe.model.executor
        # the workers load the installed plugins: a registry with others trains here
        if not self.registry.installed_only or training_workers(section.type, section.workers, len(self.tasks())) < 2:
            return {}
        digests: dict[str, str] = {}
        for task in self.tasks():  # the records first, here: one that fails is this process's to say
            with self._task_stage(task, "train"):
                digests[task.name] = segments_digest(self._segments(task))
        wanted = [t.name for t in self.tasks() if not self._reusable(t, digests[t.name])]
        workers = training_workers(section.type, section.workers, len(wanted))
        if workers < 2:
            return {}
        return train_elsewhere(self, wanted, workers)

    def _trained_on_other_segments(self, ckpt_dir: Path, digests: dict[str, str]) -> bool:
        """Whether the checkpoint's training.json names other segments than the segments stage's
        record holds now (one from before segments were recorded in it names none, and is kept)."""
        trained = (read_json_object(ckpt_dir / "training.json") or {}).get("segments")
        if not isinstance(trained, dict) or all(trained.get(t) in (None, d) for t, d in digests.items()):
            return False
        self._say(f"training {', '.join(digests)}: made from other segments than segments/ holds now; training again")
        return True

    def _train_together(self, policy: Any) -> dict[str, str]:
        """Multi-task: one checkpoint for every task of the recipe; each task's DONE names it."""

        tasks = self.tasks()
        shared = self.run_dir / "checkpoints" / MULTITASK_DIR
        try:
            records = {t.name: self._segments(t) for t in tasks}
        except FociError as exc:  # one model for all: it fails for all, the run still reports
            return self._failed_together(tasks, exc)
        digests = {name: segments_digest(record) for name, record in records.items()}
        if (
            (shared / MARKER).exists()
            and not self.fresh
            and not any(self._made_from_other_demos(shared / "training.json", t, "training") for t in tasks)
            and not self._trained_on_other_segments(shared, digests)
        ):
            self._say(f"training {', '.join(t.name for t in tasks)} together: reusing {shared}")
        else:
            start_training(shared, self.run_dir, self.recipe, self._made_from(tasks), self.fresh)
            started = time.perf_counter()
            try:
                demos = {t.name: self.learning_demos(t) for t in tasks}
                given = {t.name: self._given_segments(t, records[t.name], demos[t.name]) for t in tasks}
                segments = {name: kwargs["segments"] for name, kwargs in given.items() if kwargs}
                path = policy.train_tasks(demos, tasks, shared, **({"segments": segments} if segments else {}))
                finish_training(shared, Path(path), started, self._made_from(tasks), digests)
            except FociError as exc:
                return self._failed_together(tasks, exc)
        path = resolve_marker(shared)
        for task in tasks:
            self.checkpoint_dir(task).mkdir(parents=True, exist_ok=True)
            mark_done(self.checkpoint_dir(task), path)
        return {t.name: str(path) for t in tasks}

    def _failed_together(self, tasks: list[TaskSpec], exc: FociError) -> dict[str, str]:
        write_json(
            self.run_dir / FAILED_FILE, {**self.failed_tasks(), **{t.name: f"train (together): {exc}" for t in tasks}}
        )
        self._say(f"training the tasks together failed: {exc}", "red")
        return {}

    def trained_checkpoint(self, task: TaskSpec) -> Path:
        """This run's checkpoint of `task`, checked against the recipe (task, model settings)."""

        folder = self.checkpoint_dir(task)
        if not (folder / MARKER).exists():
            raise MissingStageError(
                f"no trained checkpoint for task '{task.name}' in {folder}: run the 'train' stage first"
            )
        check_checkpoint(folder, self.recipe, task.name)
        return resolve_marker(folder)

    def results_path(self) -> Path:
        return self.run_dir / "results.jsonl"

    def read_results(self) -> list[dict[str, Any]]:
        """The episodes of results.jsonl, checked line by line (a line of the wrong shape is a
        DataFileError naming it; a last line cut short by a kill is left out)."""
        return [row for _, row in read_rows(self.results_path())]

    def stage_evaluate(self, checkpoints: dict[str, Path] | None = None) -> list[dict[str, Any]]:
        ckpts = {
            task.name: Path((checkpoints or {}).get(task.name) or self.trained_checkpoint(task))
            for task in self.tasks()
            if task.name in (checkpoints or {}) or checkpoints is None
        }
        evaluate_folders([FolderEvaluation(self, ckpts, adopt_parts=True)], self.console)
        return self.read_results()

    def stage_report(self) -> dict[str, Any]:
        numbered = read_rows(self.results_path())
        ev = self.recipe.model.evaluation
        check_rows(self.run_dir, self.recipe.model.tasks, SeedList(ev.seed, ev.episodes, ev.runs), numbered)
        rows = [row for _, row in numbered]
        summary = summarise(rows, self.recipe, read_warmups(self.run_dir), self.failed_tasks())
        write_json(self.run_dir / "results.json", summary)
        write_report(self.run_dir, self.recipe, summary)
        return summary


def evaluate_run(
    recipe: Recipe, out: Path, checkpoints: dict[str, Path], fresh: bool = False, console: Console | None = None
) -> dict[str, Any]:
    """Evaluate trained `checkpoints` with `recipe` into the run folder `out`, then report; no
    training (`foci eval`, and ablation variants that differ at evaluation only)."""

    for task, path in checkpoints.items():  # its recipe.yaml and versions.json would be overwritten
        if Path(path).resolve() == Path(out).resolve():
            raise FociError(
                f"--out {out} is the checkpoint of '{task}' itself: its results would overwrite the "
                "checkpoint's own files; give another --out (the default is <checkpoint>/eval)"
            )
    pipeline = Pipeline(recipe, out, fresh=fresh, console=console or Console())
    with released_after(out):
        if fresh and holds_results(out):  # the old results go only once the checkpoints load
            _loads(FolderEvaluation(pipeline, checkpoints))
        elif not fresh:  # results of another checkpoint are refused before the folder is touched
            check_same_checkpoints(out, checkpoints, read_rows(out / "results.jsonl"), record=False)
        prepare_run_dir(recipe, out, fresh=fresh)
        try:
            pipeline.stage_evaluate(checkpoints)
        finally:
            pipeline.parts.close()
        return pipeline.stage_report()


def run_recipe(
    recipe: Recipe,
    out: Path,
    fresh: bool = False,
    stages: Iterable[str] = STAGES,
    console: Console | None = None,
    demos_dir: Path | None = None,
) -> dict[str, Any]:
    pipeline = Pipeline(recipe, out, fresh=fresh, demos_dir=demos_dir or out / "demos", console=console or Console())
    return pipeline.run(stages)


ProgressCallback = Callable[[dict[str, float]], None]
