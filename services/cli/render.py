"""CLI commands for the preview video: `grip render`, `grip bench render`. `register(app)` adds
them to the `grip` Typer app."""

from __future__ import annotations

import json
from pathlib import Path

import typer


def _fail(message: str) -> typer.Exit:
    typer.echo(f"error: {message}", err=True)
    return typer.Exit(2)


def render(
    result: Path = typer.Argument(..., help="RESULT.npz from `grip process`"),
    out: Path = typer.Option(..., help="MP4 to write"),
    seconds: float = typer.Option(60.0, help="length of the preview: the first N seconds"),
    full: bool = typer.Option(False, "--full", help="the whole session instead"),
) -> None:
    """Render the preview video of a RESULT (640×360, 30 fps, H.264) offscreen on the CPU."""
    from services.render import render_video
    from services.render.gl import RenderUnavailable
    from services.result import Result

    if not full and not seconds > 0:
        raise _fail(f"--seconds {seconds}: must be positive (or use --full)")
    try:
        arrays = Result.load(result)
        info = render_video(arrays, out, seconds=None if full else seconds)
    except ValueError as e:
        raise _fail(str(e)) from e
    except RenderUnavailable as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(1) from e
    typer.echo(f"wrote {out} ({info.frames} frames, {info.seconds:.1f} s, "
               f"{info.size_bytes / 1e6:.2f} MB) in {info.wall_s:.1f} s "
               f"({info.frames / info.wall_s:.0f} frames/s, start-up included)")


def bench_render(
    seconds: float = typer.Option(6.0, min=1.0, help="length of the benchmark video"),
    rounds: int = typer.Option(4, min=1, help="alternating blocks per scene (paired)"),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Preview rendering speed at 640×360 on the CPU: the one-mesh scene beside the previous
    one-node-per-part scene (paired, one run), and render + encode."""
    from services.render.bench import bench, limits

    r = bench(seconds, rounds=rounds)
    if as_json:
        typer.echo(json.dumps(r | {"limits": limits(r)}, indent=2))
        return
    typer.echo(f"render {r['width']}×{r['height']} on {r['gl_renderer']} "
               f"({r['cpus']} CPUs, load average {r['load_average_before']} before, "
               f"{r['load_average_after']} after), {r['frames']} frames × {r['rounds']} "
               "rounds per scene:")
    typer.echo(f"  render, one mesh:           {r['render_fps']:6.1f} frames/s")
    typer.echo(f"  render, previous (parts):   {r['previous_render_fps']:6.1f} frames/s")
    cpu = r["cpu_ms_per_frame"]
    typer.echo(f"  CPU per frame (all threads): one mesh {cpu['one_mesh']:.1f} ms, previous "
               f"{cpu['parts']:.1f} ms")
    typer.echo(f"  speed-up, paired rounds:    {r['speedup_median']:.2f}× median "
               f"({r['speedup_range'][0]:.2f}–{r['speedup_range'][1]:.2f}×)")
    typer.echo(f"  render + encode, one mesh:  {r['render_encode_fps']:6.1f} frames/s "
               f"(encode alone {r['encode_fps']:.0f} frames/s)")
    typer.echo(f"  target 90 frames/s (render): {'met' if r['render_fps'] >= 90 else 'not met'}")
    typer.echo(f"  limits: {limits(r)}")


def register(app: typer.Typer) -> None:
    """Add `render` and `bench render` to `app`."""
    app.command("render")(render)
    from services.cli.platform import bench_group

    bench_group(app).command("render")(bench_render)
