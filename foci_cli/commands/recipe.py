"""`foci recipe validate|show|template`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer
import yaml

from foci_core.cli import FociTyper, console, print_json, say, styled
from foci_core.errors import FociError, PluginFault, RecipeError
from foci_core.files import check_output_file, write_text_atomic
from foci_core.recipes.recipe import Recipe, load_recipe, template

SET_HELP = "Override a recipe value: --set segmenter.penalty=0.4 (repeatable)."


def _scalar(value: Any) -> str:
    return yaml.safe_dump(value, default_flow_style=True, width=10_000).strip().removesuffix("\n...").strip()


def annotated_yaml(resolved: dict[str, Any], sources: dict[str, str]) -> str:
    """The resolved recipe as YAML, each value followed by `# where it came from`."""
    rows: list[tuple[str, str]] = []

    def walk(value: Any, path: list[Any], depth: int) -> None:
        for key, child in value.items():
            dotted = ".".join(map(str, path + [key]))
            indent = "  " * depth
            if isinstance(child, dict) and child:
                rows.append((f"{indent}{key}:", ""))
                walk(child, path + [key], depth + 1)
            else:
                rows.append((f"{indent}{key}: {_scalar(child)}", sources.get(dotted, "default")))

    walk(resolved, [], 0)
    width = max(len(text) for text, _ in rows)
    return "\n".join(f"{text:<{width}}  # {src}" if src else text for text, src in rows) + "\n"


# Parts `foci recipe validate` does not build: the simulator starts SAPIEN and its renderer
# (seconds on an idle machine, minutes on a loaded one); its settings are validated all the same.
NOT_BUILT = ("simulator",)


def build_parts(recipe: Recipe) -> None:
    """Build each part of `recipe` (but NOT_BUILT) as a run would, so that what only building finds
    (a part's parameter naming another part that is not installed) is one line now, not a
    failure minutes into a run. The parts are not connected: that needs the simulator."""
    from foci_core.plugins.registry import get_registry

    registry = get_registry()
    for kind, choice in recipe.parts.items():
        if kind in NOT_BUILT:
            continue
        try:
            registry.build(kind, choice.canonical, choice.config)
        except PluginFault:
            raise  # the plugin's own bug, said to be so (exit code 1)
        except FociError as exc:
            where = recipe.raw.origin_of((kind,)) if recipe.raw is not None else None
            raise RecipeError(f"{where or recipe.source}: {kind}: {choice.name} cannot be built: {exc}") from None


def attach(app: typer.Typer) -> None:
    group = FociTyper(help="Check, explain and write recipes.")
    app.add_typer(group, name="recipe")

    @group.command("validate")
    def validate(
        file: Path = typer.Argument(..., help="Recipe YAML file."),
        set_: list[str] = typer.Option([], "--set", help=SET_HELP),
        as_json: bool = typer.Option(False, "--json", help="Print the resolved recipe as JSON."),
        no_build: bool = typer.Option(False, "--no-build", help="Check the settings only; build no part."),
    ) -> None:
        """Validate a recipe (every check `foci run` makes) and build each of its parts but the simulator
        (starting SAPIEN takes from seconds to minutes; its settings are checked); print it resolved,
        with every default filled in."""
        recipe = load_recipe(file, set_)
        if not no_build:
            build_parts(recipe)
        if as_json:
            print_json(
                {"valid": True, "file": str(file), "recipe": recipe.resolved(), "plugins": recipe.plugin_versions()}
            )
            return
        say(styled("valid", "green"), f": {file}")
        console.print(recipe.to_yaml(), highlight=False, soft_wrap=True)

    @group.command("show")
    def show(
        file: Path = typer.Argument(..., help="Recipe YAML file."),
        set_: list[str] = typer.Option([], "--set", help=SET_HELP),
        as_json: bool = typer.Option(False, "--json", help="Print JSON: the recipe and each value's source."),
    ) -> None:
        """The resolved recipe (its bases applied, defaults filled in) with where each value came from."""
        recipe = load_recipe(file, set_)
        sources = recipe.sources()
        if as_json:
            print_json(
                {
                    "file": str(file),
                    "files": recipe.raw.files if recipe.raw else [str(file)],
                    "recipe": recipe.resolved(),
                    "sources": sources,
                }
            )
            return
        files = recipe.raw.files if recipe.raw else [str(file)]
        say(f"# {file}" + (f" (bases: {', '.join(files[1:])})" if len(files) > 1 else ""))
        console.print(annotated_yaml(recipe.resolved(), sources), highlight=False, end="", soft_wrap=True)

    @group.command("template")
    def template_cmd(
        out: Path | None = typer.Option(None, "--out", "-o", help="Write to this file instead of stdout."),
        as_json: bool = typer.Option(False, "--json", help="Print JSON instead of YAML."),
    ) -> None:
        """A recipe with every part at its default, generated from the installed plugins."""
        if out is not None:
            check_output_file(out, "--out")
        data = template()
        if as_json:
            print_json(data)
            return
        text = "# Generated by `foci recipe template` from the installed plugins.\n" + yaml.safe_dump(
            data, sort_keys=False
        )
        if out:
            write_text_atomic(out, text)
            say(f"wrote {out}")
        else:
            typer.echo(text, nl=False)
