"""`grip`: the one command line of the platform."""

from __future__ import annotations

import json
from pathlib import Path

import typer

app = typer.Typer(help="GRIP: physics-based motion capture from four wearables.",
                  no_args_is_help=True, add_completion=False)


@app.command()
def humanoid(
    height: float = typer.Option(1.75, help="subject height, m"),
    mass: float = typer.Option(70.0, help="subject mass, kg"),
    out: Path = typer.Option(..., help="MJCF file to write"),
) -> None:
    """Write the subject-scaled MuJoCo humanoid (MJCF)."""
    from services.body.humanoid import build_mjcf

    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(build_mjcf(height, mass))
    typer.echo(f"wrote {out}")


@app.command()
def synth(
    out: Path = typer.Option(..., help="directory for the session files"),
    sequences: int = typer.Option(8, min=1, help="number of sequences"),
    seconds: float = typer.Option(10.0, min=1.0, help="length of each sequence, s"),
    seed: int = typer.Option(0, help="random seed (the output is deterministic in it)"),
    noise: bool = typer.Option(True, help="apply the sensor noise model"),
    workers: int = typer.Option(0, help="processes (0: one per core)"),
) -> None:
    """Synthesise sessions with exact ground truth from procedural motion."""
    from services.sensors.dataset import synthesize

    paths = synthesize(out, sequences=sequences, seconds=seconds, seed=seed, noise=noise,
                       workers=workers or None)
    typer.echo(f"wrote {len(paths)} sessions to {out}")


@app.command()
def validate(
    file: Path = typer.Argument(..., help="session file (.npz or .csv)"),
    as_json: bool = typer.Option(False, "--json", help="print the problems as JSON"),
) -> None:
    """Check a session file against format v1; exit 0 when valid, 2 when not."""
    from services.sensors.format import load_and_validate

    problems = load_and_validate(file)
    if as_json:
        typer.echo(json.dumps({"file": str(file), "valid": not problems,
                               "problems": [p.model_dump() for p in problems]}, indent=2))
    elif problems:
        typer.echo(f"{file}: {len(problems)} problem(s)")
        for p in problems:
            typer.echo(f"  {p.field}: {p.problem}")
    else:
        typer.echo(f"{file}: valid")
    raise typer.Exit(2 if problems else 0)


if __name__ == "__main__":
    app()
