"""CLI commands `grip bench process` and `grip bench scale`. `register(app)` adds them to the
`grip` Typer app."""

from __future__ import annotations

import json
from pathlib import Path

import typer


def _floats(text: str, option: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError as e:
        raise typer.BadParameter(f"{text!r}: give numbers separated by commas",
                                 param_hint=option) from e
    if not values or any(not v > 0 for v in values):
        raise typer.BadParameter(f"{text!r}: give positive numbers", param_hint=option)
    return values


def bench_process(
    minutes: str = typer.Option("1,10,30", help="session lengths, minutes, comma-separated"),
    work: Path = typer.Option(Path("var/bench/process"), help="sessions and results go here"),
    timeout: float = typer.Option(3600.0, help="seconds allowed for each length"),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Wall time and peak RSS of `grip process` per session length, each in a fresh process
    (KinematicsNet, physics, analysis; no preview)."""
    from services.cli.bench_process import bench

    r = bench(_floats(minutes, "--minutes"), work, timeout)
    if as_json:
        typer.echo(json.dumps(r, indent=2))
        return
    typer.echo(f"grip process on synthetic sessions, one fresh process each ({r['cpus']} CPUs):")
    typer.echo("  minutes   wall s  pipeline s/min  CPU s/min  peak RSS MiB (× first)  real time"
               "  load")
    for row in r["rows"]:
        typer.echo(f"  {row['minutes']:7g} {row['wall_s']:8.1f} "
                   f"{row['pipeline_s_per_input_min']:15.2f} {row['cpu_s_per_input_min']:10.2f} "
                   f"{row['peak_rss_mib']:12.0f} "
                   f"{row['peak_rss_vs_first']:9.2f}× {row['real_time_factor']:9.1f}× "
                   f"{row['load_average_before']:5.1f}")
        stages = ", ".join(f"{k} {v:.1f} s" for k, v in row["stages_s"].items())
        typer.echo(f"           stages: {stages}")
    sm = r["summary"]
    typer.echo(f"  longest session's peak RSS: {sm['peak_rss_longest_mib']:.0f} MiB, "
               f"{sm['peak_rss_longest_vs_shortest']:.2f}× the shortest's; time per input "
               f"minute within ±{sm['cpu_s_per_min_spread_pct']:.1f} % of the median (CPU), "
               f"±{sm['pipeline_s_per_min_spread_pct']:.1f} % (pipeline wall)")


def bench_scale(
    workers: str = typer.Option("1,2", help="worker processes to compare, comma-separated"),
    sessions: int = typer.Option(6, min=1, help="different 60 s sessions uploaded at once"),
    database_url: str = typer.Option("postgresql://postgres@127.0.0.1:5432/postgres",
                                     help="PostgreSQL (a private schema is made and dropped)"),
    broker_url: str = typer.Option("redis://127.0.0.1:6379/14",
                                   help="Redis (private queues, deleted afterwards)"),
    work: Path = typer.Option(Path("var/bench/scale"), help="sessions, blobs and logs"),
    timeout: float = typer.Option(1800.0, help="seconds allowed for each worker count"),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Sessions processed per minute by N worker processes on the production stack
    (PostgreSQL, Redis, blobs on files; no preview), each run processed exactly once."""
    from services.cli.bench_scale import bench

    counts = [int(w) for w in _floats(workers, "--workers")]
    r = bench(counts, sessions, work, database_url, broker_url, timeout)
    if as_json:
        typer.echo(json.dumps(r, indent=2))
        return
    typer.echo(f"{sessions} × 60 s sessions, production stack ({r['cpus']} CPUs, load average "
               f"{r['load_average_before']} before):")
    typer.echo("  workers  sessions/min  makespan s  × first  processed  failed  twice  used")
    for row in r["rows"]:
        typer.echo(f"  {row['workers']:7d} {row['sessions_per_min']:13.2f} "
                   f"{row['makespan_s']:11.1f} {row['speedup_vs_first']:7.2f}× "
                   f"{row['processed']:10d} {row['failed']:7d} "
                   f"{row['claimed_more_than_once']:6d} {row['worker_processes_used']:5d}")


def register(app: typer.Typer) -> None:
    """Add `bench process` and `bench scale` to `app`."""
    from services.cli.platform import bench_group

    bench_group(app).command("process")(bench_process)
    bench_group(app).command("scale")(bench_scale)
