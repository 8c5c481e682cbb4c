"""A recipe's own sections (name, tasks, demos, evaluation, executor) as typed models that refuse what
cannot be meant; each part's section is the part's own config."""

from __future__ import annotations

import re
from typing import Any, Literal

from pydantic import Field, field_validator, model_validator

from foci_core.parts.config import LARGEST_INT, CheckedModel
from foci_core.plugins.registry import PART_KINDS

# A run folder is runs/<name>/: the name is one plain path component.
NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]{0,99}$")

RUN_SEED_STRIDE = 100_000  # seeds per run: the most episodes a run may have


class _Section(CheckedModel):
    pass


class DemosSection(_Section):
    """How the demonstrations are collected."""

    count: int = Field(1, ge=1, le=1000, description="demonstrations per task (the method needs one)")
    seed: int = Field(0, ge=0, le=LARGEST_INT, description="seed of the first demo; demo k uses seed + k")
    keep_failures: bool = False
    max_attempts: int = Field(20, ge=1, le=1000, description="expert attempts per kept demo before giving up")
    simulator: dict[str, Any] = Field(
        default_factory=dict,
        description="simulator settings that differ while the demos are recorded, merged over the "
        "simulator's own: e.g. {perturbations: {object_scale: [0.8, 1.0]}} records objects "
        "of sizes the evaluation does not draw",
    )


class EvaluationSection(_Section):
    """How the trained policy is evaluated."""

    episodes: int = Field(25, ge=1, le=RUN_SEED_STRIDE, description="unseen episodes per run")
    runs: int = Field(3, ge=1, le=1000, description="independent runs (different seeds) for mean and std")
    seed: int = Field(10_000, ge=0, le=LARGEST_INT, description="first episode seed; disjoint from the demo seeds")
    plot_episodes: list[int] = Field(
        default_factory=list, description="episode indices whose predicted and executed TCP paths are plotted"
    )
    video_episodes: list[int] = Field(
        default_factory=list, description="episode indices filmed by the simulator's render camera (MP4 + GIF)"
    )


class ExecutorSection(_Section):
    """Where evaluation episodes run; results are the same on each (docs/scaling.md)."""

    type: Literal["auto", "serial", "local", "ray"] = Field(
        "auto",
        description="auto: local where each of two or more workers gets 48 episodes or more, "
        "else serial; serial: one after another here; local: a process pool over "
        "this machine's cores; ray: Ray actors on a cluster (pip install 'foci[ray]')",
    )
    workers: int = Field(
        0, ge=0, le=100_000, description="parallel workers; 0: one per core (local) or per CPU of the Ray cluster"
    )
    address: str | None = Field(
        None,
        description="ray: the cluster to join (RAY_ADDRESS, when set, wins); "
        "none: a Ray instance started on this machine",
    )

    @model_validator(mode="before")
    @classmethod
    def _short_form(cls, data: Any) -> Any:
        return {"type": data} if isinstance(data, str) else data  # `executor: ray`


class RecipeModel(_Section):
    name: str = "recipe"
    seed: int = Field(0, ge=0, le=LARGEST_INT)
    tasks: list[str] = Field(default_factory=lambda: ["stack-cube"], min_length=1)
    demos: DemosSection = Field(default_factory=DemosSection)
    evaluation: EvaluationSection = Field(default_factory=EvaluationSection)
    executor: ExecutorSection = Field(default_factory=ExecutorSection)

    @field_validator("name")
    @classmethod
    def _plain_folder_name(cls, name: str) -> str:
        if not NAME_PATTERN.match(name) or name in (".", ".."):
            raise ValueError(
                f"{name!r} is not a plain folder name (the run folder is runs/<name>/): "
                "use up to 100 letters, digits, '.', '_', '+' or '-', starting with a letter or digit"
            )
        return name


SECTION_KEYS = set(RecipeModel.model_fields)


TOP_LEVEL_KEYS = SECTION_KEYS | set(PART_KINDS)


# sections with a short form `key: name` for `key: {type: name}`
SHORT_FORMS = (*PART_KINDS, "executor")
