"""`foci doctor`: is this machine ready to run Foci?"""

from __future__ import annotations

import typer
from rich.text import Text

from foci_core.cli import console, print_json, print_table, styled


def attach(app: typer.Typer) -> None:
    @app.command("doctor")
    def doctor(
        as_json: bool = typer.Option(False, "--json", help="Print JSON."),
        no_render: bool = typer.Option(
            False, "--no-render", help="Skip checks that start a device (the render-device probe)."
        ),
    ) -> None:
        """Check Python and what each installed plugin needs (torch, SAPIEN and its render device, ...)."""
        from foci_core.plugins.doctor import run_checks

        checks = run_checks(probe_devices=not no_render)
        ok = all(c.ok for c in checks)
        if as_json:
            print_json({"ok": ok, "checks": [c.to_dict() for c in checks]})
        else:
            print_table(
                "foci doctor",
                ["check", "asked by", "status", "detail", "fix"],
                [
                    [
                        c.name,
                        c.source,
                        Text("ok", style="green") if c.ok else Text("missing", style="red"),
                        c.detail,
                        "" if c.ok else c.fix,
                    ]
                    for c in checks
                ],
            )
            console.print(styled("all good", "green") if ok else styled("some checks failed: see 'fix'", "red"))
        if not ok:
            raise typer.Exit(1)
