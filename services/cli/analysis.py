"""CLI commands for clinicians and gait labs: `grip report`, `grip import c3d|opensim|device`,
`grip export`, `grip eval lab`. `register(app)` adds them to the `grip` Typer app."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import typer

from services.result import Result, SubjectSize


def _subject(arrays: Result, session: Path | None, height: float | None,
             mass: float | None) -> SubjectSize:
    """Subject from the options, else the session file, else what the RESULT carries."""
    known = arrays.subject
    if session is not None:
        from services.sensors.format import read_session

        s = read_session(session).meta.subject
        known = SubjectSize(s.height_m, s.mass_kg)
    return SubjectSize(height if height is not None else known.height_m,
                       mass if mass is not None else known.mass_kg)


def _fail(message: str) -> typer.Exit:
    typer.echo(f"error: {message}", err=True)
    return typer.Exit(2)


def _sub_app(app: typer.Typer, name: str, help_text: str) -> typer.Typer:
    """The app's sub-command group `name`, created when it does not exist yet."""
    for group in app.registered_groups:
        if group.name == name and group.typer_instance is not None:
            return group.typer_instance
    sub = typer.Typer(help=help_text, no_args_is_help=True)
    app.add_typer(sub, name=name)
    return sub


def report(
    result: Path = typer.Argument(..., help="RESULT.npz from `grip process`"),
    as_json: bool = typer.Option(False, "--json", help="print the full analysis as JSON"),
    session: Path = typer.Option(None, help="session file, for the subject's height and mass"),
    height: float = typer.Option(None, help="subject height, m"),
    mass: float = typer.Option(None, help="subject mass, kg (joint moments need it)"),
) -> None:
    """Clinical gait report: spatio-temporal parameters, symmetry, joint angle curves."""
    from services.analysis.gait import analyse
    from services.analysis.report import format_report

    try:
        arrays = Result.load(result)
        analysis = analyse(arrays, _subject(arrays, session, height, mass))
    except ValueError as e:
        raise _fail(str(e)) from e
    typer.echo(json.dumps(analysis, indent=2) if as_json else format_report(analysis))


def export(
    result: Path = typer.Argument(..., help="RESULT.npz from `grip process`"),
    fmt: str = typer.Option(..., "--format", help="c3d, trc, mot, bvh or csv"),
    out: Path = typer.Option(None, help="file to write (default: RESULT with the format's "
                                        "suffix)"),
    session: Path = typer.Option(None, help="session file, for the subject's height and mass"),
    height: float = typer.Option(None, help="subject height, m"),
    mass: float = typer.Option(None, help="subject mass, kg"),
) -> None:
    """Write a run in a gait-lab format (C3D, OpenSim .trc / .mot, BVH, CSV)."""
    from services.analysis.exports import export as export_bytes

    try:
        arrays = Result.load(result)
        data = export_bytes(arrays, fmt, _subject(arrays, session, height, mass),
                            name=result.stem)
    except ValueError as e:
        raise _fail(str(e)) from e
    target = out or result.with_suffix("." + fmt.lower().lstrip("."))
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_bytes(data)
    typer.echo(f"wrote {target} ({len(data)} bytes)")


def _imported(session: Any, out: Path) -> str:
    d = session.meta.devices
    wrists = "synthetic" if d.get("left_wrist", {}).get("synthetic") else "from arm markers"
    cover = ", ".join(f"{k} {d[k].get('plate_coverage_pct', 0):.0f} %" for k in ("left", "right"))
    warned = [w for w in session.meta.notes.split("; ") if w.startswith("warning: ")]
    return (f"wrote {out} ({session.num_frames} frames at {session.fps:.0f} Hz, "
            f"{session.duration:.1f} s; wrists {wrists}; stance on plates: {cover})"
            + "".join(f"\n{w}" for w in warned))


def import_c3d(
    file: Path = typer.Argument(..., help="C3D file (markers, force plates, events)"),
    out: Path = typer.Option(..., help="SESSION.npz to write"),
    height: float = typer.Option(None, help="subject height, m (when the file lacks it)"),
    mass: float = typer.Option(None, help="subject mass, kg (when the file lacks it)"),
    marker_set: str = typer.Option(None, help="marker set name or YAML path (default: "
                                              "best match)"),
    up: str = typer.Option(None, help="the file's vertical axis, x/y/z (default: detected)"),
) -> None:
    """Import a C3D recording as a session with virtual wearables and lab truth."""
    from services.lab import import_c3d as run

    try:
        session = run(file, out, height_m=height, mass_kg=mass, marker_set=marker_set, up=up)
    except ValueError as e:
        raise _fail(str(e)) from e
    typer.echo(_imported(session, out))


def import_opensim(
    markers: Path = typer.Argument(..., help="OpenSim .trc marker file"),
    grf: Path = typer.Argument(..., help="OpenSim .mot ground reaction forces"),
    out: Path = typer.Option(..., help="SESSION.npz to write"),
    height: float = typer.Option(None, help="subject height, m (OpenSim files carry none)"),
    mass: float = typer.Option(None, help="subject mass, kg (OpenSim files carry none)"),
    marker_set: str = typer.Option(None, help="marker set name or YAML path"),
    up: str = typer.Option(None, help="the files' vertical axis (default: detected from the "
                                      "markers; OpenSim's is y)"),
    loads: Path = typer.Option(None, help="OpenSim ExternalLoads .xml assigning force columns "
                                          "to feet"),
) -> None:
    """Import an OpenSim .trc + .mot / .sto pair as a session with virtual wearables."""
    from services.lab import import_opensim as run

    try:
        session = run(markers, grf, out, height_m=height, mass_kg=mass, marker_set=marker_set,
                      up=up, loads=loads)
    except ValueError as e:
        raise _fail(str(e)) from e
    typer.echo(_imported(session, out))


def import_device(
    recording: Path = typer.Argument(..., help="raw recording folder (manifest.yaml + one CSV "
                                               "per device), or that folder as a .zip"),
    out: Path = typer.Option(..., help="SESSION.npz to write"),
) -> None:
    """Calibrate a raw wearable recording (watches, insoles) into a session."""
    from services.sensors.devices import import_device as run

    try:
        cal = run(recording, out)
    except ValueError as e:
        raise _fail(str(e)) from e
    s = cal.session
    typer.echo(f"wrote {out} ({s.num_frames} frames at {s.fps:.0f} Hz, {s.duration:.1f} s)")
    for name, q in cal.quality.items():
        shown = ", ".join(f"{k} {v}" for k, v in q.items() if v is not None)
        typer.echo(f"  {name}: {shown}")


def eval_lab(
    files: list[Path] = typer.Argument(None, help=".c3d files, .trc + .mot pairs, gaitmap "
                                                  "folders (default: the synthetic control "
                                                  "and all shared recordings)"),
    out: Path = typer.Option(Path("docs/validation.md"), help="markdown report to write"),
    as_json: bool = typer.Option(False, "--json", help="print the scores as JSON"),
    window: float = typer.Option(0.0, help="seconds: the short-trial benchmark instead (the "
                                           "kinematic estimate on windows of this length; "
                                           "its section of OUT is replaced)"),
    kinematics: Path = typer.Option(None, help="KinematicsNet weights for --window "
                                               "(default: shipped)"),
) -> None:
    """Run the platform on real gait-lab recordings and score it against the lab."""
    from services.lab import validation as vl
    from services.lab import windows as lw
    from services.lab.validation_report import markdown
    from services.settings import get_settings
    from services.weights.manifest import model_version

    try:
        recs = vl.recordings_from_paths(files) if files else vl.default_recordings()
    except (ValueError, FileNotFoundError) as e:
        raise _fail(str(e)) from e
    if not recs:
        raise _fail(f"no recordings found under {vl.realdata_dir()}")
    old = out.read_text() if out.exists() else ""
    if window > 0:
        _eval_windows(recs, window, kinematics, out, old, as_json)
        return
    rows = vl.evaluate(recs)
    settings = get_settings()
    md = markdown(rows, model_version(settings.weights_dir, settings.dynamics_base))
    if lw.section_of(old):
        md = lw.with_section(md, lw.section_of(old))
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(md)
    if as_json:
        typer.echo(json.dumps([{"recording": r.recording.name, "kind": r.recording.kind,
                                "scores": r.scores, "error": r.error} for r in rows],
                              indent=2, default=str))
    else:
        typer.echo(md)
    typer.echo(f"wrote {out}", err=True)


def _eval_windows(recs: list, window: float, kinematics: Path | None, out: Path, old: str,
                  as_json: bool) -> None:
    """`grip eval lab --window`: write the benchmark's section of `out` and print it."""
    from services.kinematics.infer import load_model
    from services.lab import windows as lw
    from services.settings import get_settings
    from services.weights.manifest import model_version

    try:
        model = load_model(kinematics) if kinematics else None
        rows, synth = lw.evaluate_windows(recs, window, model)
    except (ValueError, FileNotFoundError) as e:
        raise _fail(str(e)) from e
    settings = get_settings()
    version = (f"kinematics file {kinematics.name}" if kinematics
               else model_version(settings.weights_dir, settings.dynamics_base))
    section = lw.markdown_section(rows, synth, window, version)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(lw.with_section(old, section))
    if as_json:
        typer.echo(json.dumps([{"recording": r.name, "kind": r.kind, "starts_s": r.starts_s,
                                "scores": r.scores, "whole": r.whole,
                                "network_filled": r.network_filled, "error": r.error}
                               for r in [*rows, synth]], indent=2, default=str))
    else:
        typer.echo(section)
    typer.echo(f"wrote {out}", err=True)


def register(app: typer.Typer) -> None:
    """Add report, import c3d|opensim, export and eval lab to `app`."""
    app.command("report")(report)
    app.command("export")(export)
    imp = _sub_app(app, "import", "Import gait-lab recordings as sessions.")
    imp.command("c3d")(import_c3d)
    imp.command("opensim")(import_opensim)
    imp.command("device")(import_device)
    ev = _sub_app(app, "eval", "Score the networks on held-out data.")
    ev.command("lab")(eval_lab)
