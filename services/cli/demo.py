"""`grip demo`: upload an example session, follow its run, save the result."""

from __future__ import annotations

import tempfile
from pathlib import Path

import httpx
import typer
from tqdm import tqdm

from services.cli.client import ApiError, GripClient

DEMO_SUBJECT = "DEMO-001"
DEMO_SEED = 2


def _local_key() -> tuple[str, int]:
    """A temporary key for demo@localhost in the local database (the embedded stack's)."""
    from services.store import accounts
    from services.store.db import transaction
    from services.store.migrate import upgrade

    upgrade()
    with transaction() as db:
        user = accounts.get_or_create_user(db, "demo@localhost", accounts.DEFAULT_ORG)
        key, row = accounts.issue_key(db, user, name="grip demo")
        return key, row.id


def _revoke(key_id: int) -> None:
    from services.store import accounts
    from services.store.db import transaction

    with transaction() as db:
        row = db.get(accounts.ApiKey, key_id)
        if row is not None:
            accounts.revoke_key(db, row.organization_id, key_id)


def example_session(directory: Path, seconds: float) -> Path:
    """A synthetic gait-lab walk (services/motion/example.py) through the noisy virtual
    sensors, written to directory/demo.npz."""
    import numpy as np

    from services.motion.example import straight_walk
    from services.sensors.format import write_session
    from services.sensors.noise import NoiseModel
    from services.sensors.synth import motion_to_session

    motion = straight_walk(DEMO_SEED, seconds)
    session = motion_to_session(motion, NoiseModel(), np.random.default_rng(DEMO_SEED + 1),
                                notes=f"grip demo: straight walk, seed {DEMO_SEED}")
    directory.mkdir(parents=True, exist_ok=True)
    return write_session(session, directory / "demo.npz")


def run_demo(api_url: str | None, key: str | None, seconds: float, out: Path,
             timeout_s: float) -> int:
    """The demo; returns the exit code (0 only when the run succeeded)."""
    from services.settings import get_settings

    base = (api_url or get_settings().resolved_api_url()).rstrip("/")
    temporary: int | None = None
    if not key:
        try:
            key, temporary = _local_key()
        except Exception as e:
            typer.echo(f"error: no API key (pass --key or GRIP_API_KEY): {e}", err=True)
            return 2
    try:
        return _demo(base, key, seconds, out, timeout_s)
    finally:
        if temporary is not None:
            _revoke(temporary)


def _demo(base: str, key: str, seconds: float, out: Path, timeout_s: float) -> int:
    with tempfile.TemporaryDirectory() as tmp, GripClient(base, key) as client:
        path = example_session(Path(tmp), seconds)
        typer.echo(f"uploading a {seconds:g} s example session to {base} …")
        try:
            code, body = client.upload(path, {"subject_code": DEMO_SUBJECT,
                                              "notes": "grip demo example session"})
            session = body["session"]
            run = body["run"] if code == 201 else client.post(
                f"/sessions/{session['id']}/runs")
        except (ApiError, httpx.TransportError) as e:
            typer.echo(f"error: {e}", err=True)
            return 1
        typer.echo(f"session {session['id']} ({'new' if code == 201 else 'uploaded before'}), "
                   f"run {run['id']}")
        with tqdm(total=100, unit="%", bar_format="{l_bar}{bar}| {n:.0f}% {postfix}") as bar:
            def show(_: str, r: dict) -> None:
                bar.n = round(100 * r["progress"])
                bar.set_postfix_str(f"{r['status']} {r['stage'] or ''}".strip())

            try:
                final = client.wait(run["id"], timeout=timeout_s, on_event=show)
            except (TimeoutError, ApiError, httpx.TransportError) as e:
                typer.echo(f"\nerror: {e}", err=True)
                return 1
            show("end", final)
        if final["status"] != "succeeded":
            typer.echo(f"run {final['id']} {final['status']}: {final.get('error')}", err=True)
            return 1
        dest = client.download(f"/runs/{final['id']}/result.npz",
                               out.resolve() / f"run-{final['id']}-result.npz")
        video = client.download(f"/runs/{final['id']}/artifacts/preview.mp4",
                                out.resolve() / f"run-{final['id']}-preview.mp4")
    links = final["links"]
    typer.echo(f"run {final['id']} succeeded in "
               f"{sum(final['timings'].values()):.1f} s of processing "
               f"({final['num_frames']} frames at {final['fps']:g} Hz)")
    typer.echo(f"  result archive: {dest}")
    typer.echo(f"  preview video:  {video}")
    for name in ("self", "frames", "metrics", "result"):
        typer.echo(f"  {name:<8} {base}{links[name]}")
    return 0
