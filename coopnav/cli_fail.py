"""The one-line error exit every `coopnav` command uses."""

import typer


def fail(text: str, code: int = 2) -> None:
    """One line on stderr; exit 2 for bad input (file, scenario, key, config), 1 when the run, the vehicle or the
    bus fails."""
    typer.echo(f"error: {text}", err=True)
    raise typer.Exit(code)
