"""The `foci` command line: a thin typer app over foci_core."""
