"""`foci plugins` and `foci tasks`: what is installed."""

from __future__ import annotations

from typing import Optional

import typer

from foci_core.registry import PART_KINDS, get_registry

from ..console import print_json, print_table


def attach(app: typer.Typer) -> None:
    @app.command("plugins")
    def plugins(
        kind: Optional[str] = typer.Option(None, "--kind", "-k", help=f"Only this kind: {', '.join(PART_KINDS)}."),
        as_json: bool = typer.Option(False, "--json", help="Print JSON."),
    ) -> None:
        """List installed parts: kind, name, aliases, distribution, version and summary."""
        registry = get_registry()
        kinds = [kind] if kind else list(PART_KINDS)
        rows = []
        for k in kinds:
            for name in registry.names(k):
                rows.append(registry.plugins[k][name].to_dict())
        if as_json:
            print_json({"kinds": list(PART_KINDS), "plugins": rows,
                        "distributions": registry.distributions})
            return
        print_table("Foci plugins", ["kind", "name", "aliases", "distribution", "version", "summary"],
                    [[r["kind"], r["name"], ", ".join(r["aliases"]), r["distribution"], r["version"],
                      r["summary"]] for r in rows])

    @app.command("tasks")
    def tasks(as_json: bool = typer.Option(False, "--json", help="Print JSON.")) -> None:
        """List tasks with their subtasks (kind, source, target, instruction)."""
        registry = get_registry()
        entries = [registry.tasks[n] for n in sorted(registry.tasks)]
        if as_json:
            print_json({"tasks": [e.to_dict() for e in entries]})
            return
        rows = []
        for e in entries:
            for i, s in enumerate(e.spec.subtasks):
                rows.append([e.spec.name if i == 0 else "", e.spec.env_id if i == 0 else "", i,
                             s.kind.value, s.source, s.target, s.instruction])
        print_table("Foci tasks", ["task", "environment", "#", "kind", "source", "target", "instruction"], rows)
