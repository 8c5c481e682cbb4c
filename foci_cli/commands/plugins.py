"""`foci plugins` and `foci tasks`: what is installed."""

from __future__ import annotations

import typer

from foci_core.cli import console, print_json, print_table
from foci_core.plugins.registry import PART_KINDS, get_registry


def attach(app: typer.Typer) -> None:
    @app.command("plugins")
    def plugins(
        kind: str | None = typer.Option(None, "--kind", "-k", help=f"Only this kind: {', '.join(PART_KINDS)}."),
        as_json: bool = typer.Option(False, "--json", help="Print JSON."),
    ) -> None:
        """List installed parts (kind, name, aliases, distribution, summary) and plugins that did not load."""
        registry = get_registry()
        kinds = [kind] if kind else list(PART_KINDS)
        rows = []
        for k in kinds:
            for name in registry.names(k):
                rows.append(registry.plugins[k][name].to_dict())
        unloaded = [*registry.broken, *registry.blocked]
        if as_json:
            print_json(
                {
                    "kinds": list(PART_KINDS),
                    "plugins": rows,
                    "distributions": registry.distributions,
                    "sources": [i.to_dict() for i in registry.sources.values()],
                }
            )
            return
        print_table(
            "Foci plugins",
            ["kind", "name", "aliases", "from", "summary"],
            [
                [
                    r["kind"],
                    r["name"],
                    ", ".join(r["aliases"]),
                    f"{r['distribution']} {r['version']}".strip(),
                    r["summary"],
                ]
                for r in rows
            ],
        )
        for info in unloaded:
            line = (
                f"broken: {info.error}"
                if info.status == "broken"
                else f"blocked: {info.source}, skipped by FOCI_PLUGINS or FOCI_DISABLE_PLUGIN_AUTOLOAD"
            )
            console.print(line, highlight=False, markup=False)
        if registry.broken:
            names = ",".join(f"no:{i.name.split(' ')[0]}" for i in registry.broken)
            console.print(
                f"the plugins above are set aside; FOCI_PLUGINS={names} skips them without a warning",
                highlight=False,
                markup=False,
            )

    @app.command("tasks")
    def tasks(as_json: bool = typer.Option(False, "--json", help="Print JSON.")) -> None:
        """List tasks with their subtasks (kind, source, target, instruction) and where they come from."""
        registry = get_registry()
        entries = [registry.tasks[n] for n in sorted(registry.tasks)]
        if as_json:
            print_json({"tasks": [e.to_dict() for e in entries]})
            return
        rows = []
        for e in entries:
            for i, s in enumerate(e.spec.subtasks):
                first = i == 0
                rows.append(
                    [
                        e.spec.name if first else "",
                        e.spec.env_id if first else "",
                        e.distribution if first else "",
                        i,
                        s.kind.value,
                        s.source,
                        s.target,
                        s.instruction,
                    ]
                )
        print_table("Foci tasks", ["task", "environment", "from", "#", "kind", "source", "target", "instruction"], rows)
