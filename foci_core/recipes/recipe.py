"""Recipes: YAML files that pick a plugin by name for each part, with its parameters.

    name: quickstart
    seed: 0
    tasks: [stack-cube]
    segmenter: {type: pelt, penalty: 0.6}   # or the short form `segmenter: fixed20`
    ...

A recipe may start from others (`base: suite.yaml`) and state only what differs; see
`foci_core.recipes.recipe_files` for how files are read and composed.

Loading validates everything up front, `foci recipe validate` exactly as `foci run`: the
sections' keys and values (a plain folder name, counts and seeds in range, evaluation seeds
apart from the demo seeds), each part's plugin name (against the registry) and its parameters
(against the plugin's config class). A mistake raises `RecipeError` with one line
`FILE:LINE: yaml.path: what is wrong; what is accepted` (or `--set KEY=VALUE: ...` where the
value came from the command line).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from foci_core.errors import PluginError, RecipeError, validation_problem
from foci_core.parts.config import LARGEST_INT, PartConfig
from foci_core.plugins.registry import PART_KINDS, Registry, get_registry
from foci_core.recipes.recipe_files import Origin, RawRecipe, compose_recipe, safe_load_bounded, short_forms_expanded
from foci_core.recipes.sections import (
    RUN_SEED_STRIDE,
    SECTION_KEYS,
    SHORT_FORMS,
    TOP_LEVEL_KEYS,
    RecipeModel,
)

# The plugin each part uses when a recipe leaves it out (the paper's choices where they exist).
DEFAULT_PARTS: dict[str, str] = {
    "simulator": "maniskill",
    "grounding": "model-search",  # the camera alone; `render-ids` is the "w/ GT masks" upper bound
    "segmenter": "pelt",
    "pose_estimator": "registration",
    "pointcloud_encoder": "pointnet2",
    "text_encoder": "hash",
    "goal_head": "gmm",
    "planner": "fcl-rrt",
    "embodiment": "panda",
    "policy": "foci",
}


@dataclass
class PartChoice:
    kind: str
    name: str  # as written (may be an alias)
    canonical: str
    config: PartConfig
    distribution: str
    version: str
    preset: dict[str, Any] = field(default_factory=dict)  # what an alias sets

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.name, **self.config.model_dump(mode="json")}


@dataclass
class Recipe:
    """A validated recipe: its sections and one validated config per part."""

    model: RecipeModel
    parts: dict[str, PartChoice]
    source: str  # file path, or "<template>"
    overrides: list[str] = field(default_factory=list)
    raw: RawRecipe | None = None  # what was written, with the origin of every value
    # kind -> the old part's parameters that a swapped-in part (`replace_parts`) did not accept
    dropped: dict[str, list[str]] = field(default_factory=dict)
    # the simulator the demos are recorded with: `simulator` with `demos.simulator` merged over it
    demo_simulator: PartChoice | None = None

    @property
    def demo_simulator_choice(self) -> PartChoice:
        return self.demo_simulator or self.parts["simulator"]

    @property
    def name(self) -> str:
        return self.model.name

    def sources(self) -> dict[str, str]:
        """Dotted key of every resolved value -> where it came from: `FILE:LINE`, the `--set`
        that gave it, the alias that presets it, or `default`."""
        out: dict[str, str] = {}

        def walk(value: Any, path: tuple[Any, ...]) -> None:
            if isinstance(value, dict) and value:
                for key, child in value.items():
                    walk(child, path + (key,))
                return
            origin = self.raw.origin_of(path, exact=True) if self.raw is not None else None
            if origin is not None:
                out[_dotted(path)] = str(origin)
                return
            choice = self.parts.get(path[0]) if path else None
            if (
                choice is not None
                and len(path) == 2
                and choice.name != choice.canonical
                and path[1] in (choice.preset or {})
            ):
                out[_dotted(path)] = f"alias '{choice.name}' of {choice.kind} '{choice.canonical}'"
            else:
                out[_dotted(path)] = "default"

        walk(self.resolved(), ())
        return out

    def resolved(self) -> dict[str, Any]:
        """Everything, defaults filled in: what a run folder records."""
        data = self.model.model_dump(mode="json")
        for kind in PART_KINDS:
            data[kind] = self.parts[kind].to_dict()
        return data

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.resolved(), sort_keys=False)

    def plugin_versions(self) -> dict[str, dict[str, str]]:
        return {
            k: {"name": p.canonical, "distribution": p.distribution, "version": p.version}
            for k, p in self.parts.items()
        }


# ---------------------------------------------------------------------------- locations


def _dotted(path: Iterable[Any]) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out or "(top level)"


class _Locator:
    """Turns a problem at a recipe path into one line naming where its value was written."""

    def __init__(self, source: str, raw: RawRecipe):
        self.source, self.raw = source, raw

    def error(self, path: list[Any], message: str) -> RecipeError:
        origin = self.raw.origin_of(path)
        return RecipeError(f"{origin or self.source}: {_dotted(path)}: {message}")


# ---------------------------------------------------------------------------- overrides


def parse_override(text: str) -> tuple[list[str], Any]:
    """'a.b=value' -> (['a', 'b'], value parsed as a YAML scalar)."""
    if "=" not in text:
        raise RecipeError(f"--set {text!r}: expected KEY.PATH=VALUE, e.g. --set segmenter.penalty=0.4")
    key, _, raw = text.partition("=")
    key = key.strip()
    if not key:
        raise RecipeError(f"--set {text!r}: the key is empty; expected KEY.PATH=VALUE")
    path = key.split(".")
    if any(not p.strip() for p in path):
        raise RecipeError(f"--set {text!r}: '{key}' has an empty part (a leading, trailing or doubled '.')")
    if not raw.strip():
        raise RecipeError(f"--set {text!r}: the value is empty; give one (write null for none)")
    try:
        value = safe_load_bounded(raw)
    except yaml.YAMLError:
        value = raw
    return [p.strip() for p in path], value


def _apply_overrides(
    raw: RawRecipe,
    overrides: Iterable[str],
    replace_parts: Mapping[str, str] | None,
    registry: Registry,
    overrides_after: Iterable[str] = (),
) -> dict[str, list[str]]:
    """Apply `--set`s, then part swaps (keeping the old part's parameters the new one accepts),
    then `overrides_after`; returns what each swap dropped."""

    def apply(texts: Iterable[str]) -> None:
        for text in texts:
            keys, value = parse_override(text)
            if keys[0] in SHORT_FORMS and len(keys) == 1 and isinstance(value, str):
                value = {"type": value}
            raw.replace(tuple(keys), value, Origin(option=f"--set {text}"))

    apply(overrides)
    dropped: dict[str, list[str]] = {}
    for kind, name in (replace_parts or {}).items():
        swapped, lost = _swapped_part(registry, kind, name, raw.data.get(kind))
        raw.replace((kind,), swapped, Origin(option=f"--{kind.replace('_', '-')} {name}"))
        if lost:
            dropped[kind] = lost
    apply(overrides_after)
    return dropped


def _swapped_part(registry: Registry, kind: str, name: str, old: Any) -> tuple[dict[str, Any], list[str]]:
    """The part `name` in place of `old`, keeping each of old's parameters that the new part
    accepts as it is (a key it has, a value that validates); returns it and the keys dropped."""
    try:
        spec, preset = registry.resolve(kind, name)
    except PluginError:
        return {"type": name}, []  # the recipe's own check reports the unknown name
    params = {k: v for k, v in old.items() if k != "type"} if isinstance(old, Mapping) else {}
    kept: dict[str, Any] = {}
    for key, value in params.items():
        if key in preset or key not in spec.config_class.model_fields:
            continue
        try:
            spec.config_class(**{**preset, **kept, key: value})
        except ValidationError:
            continue
        kept[key] = value
    return {"type": name, **kept}, sorted(set(params) - set(kept))


# ---------------------------------------------------------------------------- loading


def load_recipe(
    path: str | Path,
    overrides: Iterable[str] = (),
    registry: Registry | None = None,
    replace_parts: Mapping[str, str] | None = None,
    overrides_after: Iterable[str] = (),
) -> Recipe:
    """Read (with its bases), override and validate a recipe file.

    `overrides` are `--set a.b=value` strings; `replace_parts` swaps a part's plugin
    (`{"segmenter": "fixed20"}`, as `foci ablate` does), keeping the old plugin's parameters that
    the new one accepts (`Recipe.dropped` lists the others); `overrides_after` apply to the
    swapped-in parts.
    """
    raw = read_raw(path)
    return _build(raw, str(path), overrides, registry, replace_parts, overrides_after)


def read_raw(path: str | Path) -> RawRecipe:
    """The file composed with its bases, before overrides and validation (`foci recipe show`)."""
    path = Path(path)
    raw = compose_recipe(path, SHORT_FORMS)
    if "name" not in raw.data:  # named after its file
        raw.data["name"] = path.stem
        raw.origins[("name",)] = Origin(option=f"{path} (its file name)")
    return raw


def build_recipe(
    data: Mapping[str, Any],
    source: str,
    overrides: Iterable[str] = (),
    registry: Registry | None = None,
    replace_parts: Mapping[str, str] | None = None,
) -> Recipe:
    """A recipe from data already in memory (a template, a test); `source` names it in errors."""
    import copy

    raw = short_forms_expanded(RawRecipe(copy.deepcopy(dict(data)), {(): Origin(source)}, [source]), SHORT_FORMS)
    return _build(raw, source, overrides, registry, replace_parts)


def _build(
    raw: RawRecipe,
    source: str,
    overrides: Iterable[str],
    registry: Registry | None,
    replace_parts: Mapping[str, str] | None,
    overrides_after: Iterable[str] = (),
) -> Recipe:
    registry = registry or get_registry()
    overrides_after = list(overrides_after)
    dropped = _apply_overrides(raw, overrides, replace_parts, registry, overrides_after)
    overrides = list(overrides) + overrides_after
    data = raw.data
    where = _Locator(source, raw)

    if "base" in data:  # load_recipe has applied and removed a file's bases
        raise where.error(["base"], "a base is read from a recipe file only; write `base:` in the file")
    for key in data:
        if key not in TOP_LEVEL_KEYS:
            accepted = ", ".join(sorted(TOP_LEVEL_KEYS | {"base"}))
            raise where.error([key], f"unknown section; accepted: {accepted}")

    sections = {k: v for k, v in data.items() if k in SECTION_KEYS}
    for key, value in sections.items():
        if key in ("demos", "evaluation") and not isinstance(value, dict):
            raise where.error([key], f"expected a mapping of settings, got {value!r}")
    try:
        model = RecipeModel(**sections)
    except ValidationError as exc:
        loc, message = validation_problem(exc, _section_keys(exc))
        raise where.error(loc, message) from None
    _check_sections(model, where)

    def check_tasks() -> None:
        for i, task in enumerate(model.tasks):
            if task not in registry.tasks:
                available = ", ".join(sorted(registry.tasks)) or "none installed"
                raise where.error(["tasks", i], f"unknown task '{task}'; available: {available}")

    # Check in the order the file is written, so the first mistake in it is the one reported.
    written = [k for k in data if k in PART_KINDS or k == "tasks"]
    order = written + [k for k in PART_KINDS if k not in written] + (["tasks"] if "tasks" not in written else [])
    parts: dict[str, PartChoice] = {}
    for kind in order:
        if kind == "tasks":
            check_tasks()
            continue
        raw_part = data.get(kind, DEFAULT_PARTS[kind])
        if isinstance(raw_part, str):
            raw_part = {"type": raw_part}
        if not isinstance(raw_part, dict):
            raise where.error([kind], f"expected a plugin name or a mapping with 'type', got {raw_part!r}")
        params = dict(raw_part)
        name = params.pop("type", None)
        if name is None:
            name = DEFAULT_PARTS[kind]
        if not isinstance(name, str):
            raise where.error([kind, "type"], f"expected a plugin name, got {name!r}")
        try:
            spec, preset = registry.resolve(kind, name)
        except PluginError as exc:
            if kind not in data:
                available = ", ".join(registry.all_names(kind)) or "none installed"
                raise where.error(
                    [kind], f"not given, and the default {kind} '{name}' is not installed; available: {available}"
                ) from None
            raise where.error([kind, "type"], str(exc)) from None
        try:
            config = spec.config_class(**{**preset, **params})
        except ValidationError as exc:
            loc, message = _part_problem(exc, spec.config_class, kind, name)
            raise where.error([kind, *loc], message) from None
        parts[kind] = PartChoice(kind, name, spec.name, config, spec.distribution, spec.version, preset)
    parts = {k: parts[k] for k in PART_KINDS}
    return Recipe(
        model,
        parts,
        source,
        overrides,
        raw,
        dropped,
        _demo_simulator(parts["simulator"], model.demos.simulator, registry, where),
    )


def _part_problem(exc: ValidationError, config_class: type, kind: str, name: str) -> tuple[list[Any], str]:
    """A part's invalid parameters as (location, message); an unknown key lists the accepted ones."""
    loc, message = validation_problem(exc)
    if exc.errors()[0].get("type") == "extra_forbidden":
        fields = ", ".join(sorted(_fields_at(config_class, loc[:-1]))) or "none"
        message = f"unknown key for {kind} '{name}'; accepted: {fields}"
    return loc, message


def _merged(base: Mapping[str, Any], changes: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in changes.items():
        old = out.get(key)
        out[key] = _merged(old, value) if isinstance(old, Mapping) and isinstance(value, Mapping) else value
    return out


def _demo_simulator(
    sim: PartChoice, changes: Mapping[str, Any], registry: Registry, where: _Locator
) -> PartChoice | None:
    """The simulator part with `demos.simulator` merged over its settings (None: no change)."""
    if not changes:
        return None
    if "type" in changes:
        raise where.error(
            ["demos", "simulator", "type"], "the demos are recorded on the recipe's simulator; change its settings only"
        )
    spec, _ = registry.resolve("simulator", sim.name)
    try:
        config = spec.config_class(**_merged(sim.config.model_dump(), changes))
    except ValidationError as exc:
        loc, message = _part_problem(exc, spec.config_class, "simulator", sim.name)
        raise where.error(["demos", "simulator", *loc], message) from None
    return PartChoice(sim.kind, sim.name, sim.canonical, config, sim.distribution, sim.version, sim.preset)


def _section_keys(exc: ValidationError) -> list[str]:
    """The keys accepted where a section's unknown key was found."""
    return sorted(_fields_at(RecipeModel, list(exc.errors()[0].get("loc", ()))[:-1]))


def _fields_at(model: type, path: list[Any]) -> list[str]:
    """Field names of the (nested) config class at `path`."""
    for key in path:
        field_info = getattr(model, "model_fields", {}).get(str(key))
        annotation = getattr(field_info, "annotation", None)
        if not (isinstance(annotation, type) and hasattr(annotation, "model_fields")):
            return []
        model = annotation
    return list(getattr(model, "model_fields", {}))


def _check_sections(model: RecipeModel, where: _Locator) -> None:
    """What no single field can check: values that only make sense together."""
    demos, ev = model.demos, model.evaluation
    seen: dict[str, int] = {}
    for i, task in enumerate(model.tasks):
        if task in seen:
            raise where.error(["tasks", i], f"'{task}' is listed twice (also tasks[{seen[task]}])")
        seen[task] = i
    for key in ("plot_episodes", "video_episodes"):
        shown: set[int] = set()
        for i, index in enumerate(getattr(ev, key)):
            if not 0 <= index < ev.episodes:
                raise where.error(
                    ["evaluation", key, i],
                    f"episode {index} does not exist: evaluation.episodes is {ev.episodes}, "
                    f"so indices go from 0 to {ev.episodes - 1}",
                )
            if index in shown:
                raise where.error(["evaluation", key, i], f"episode {index} is listed twice")
            shown.add(index)
    last_demo_seed = demos.seed + demos.count * demos.max_attempts - 1
    if last_demo_seed > LARGEST_INT:
        raise where.error(["demos", "seed"], f"the demo seeds would run to {last_demo_seed}, beyond {LARGEST_INT}")
    # run r plays seeds ev.seed + RUN_SEED_STRIDE * r + (0 .. episodes - 1) (foci_core.running.episode_rows)
    last_seed = ev.seed + RUN_SEED_STRIDE * (ev.runs - 1) + ev.episodes - 1
    if last_seed > LARGEST_INT:
        raise where.error(["evaluation", "seed"], f"the episode seeds would run to {last_seed}, beyond {LARGEST_INT}")
    for run in range(ev.runs):
        first = ev.seed + RUN_SEED_STRIDE * run
        if first <= last_demo_seed and first + ev.episodes - 1 >= demos.seed:
            raise where.error(
                ["evaluation", "seed"],
                f"{ev.seed} overlaps the demo seeds {demos.seed}..{last_demo_seed} (demos.seed + "
                f"demos.count x demos.max_attempts): run {run} plays seeds {first}.."
                f"{first + ev.episodes - 1} (evaluation.seed + {RUN_SEED_STRIDE} x run + episode); use an "
                f"evaluation.seed of at least {last_demo_seed + 1}, or a demos.seed above "
                f"{last_seed}",
            )


def template(registry: Registry | None = None) -> dict[str, Any]:
    """A full recipe with every default, generated from the registry so it cannot drift."""
    registry = registry or get_registry()
    data: dict[str, Any] = RecipeModel().model_dump(mode="json")
    if data["tasks"][0] not in registry.tasks and registry.tasks:
        data["tasks"] = [sorted(registry.tasks)[0]]
    for kind in PART_KINDS:
        name = DEFAULT_PARTS[kind]
        if name not in registry.plugins[kind] and registry.plugins[kind]:
            name = registry.names(kind)[0]
        if name in registry.plugins[kind]:
            spec = registry.plugins[kind][name]
            data[kind] = {"type": name, **spec.config_class().model_dump(mode="json")}
        else:
            data[kind] = {"type": name}
    return data
