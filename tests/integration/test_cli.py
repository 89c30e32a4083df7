"""The platform commands of `grip`: registration, db upgrade, admin keys, the demo."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
from platform_stack import Stack, free_port, needs_weights
from sqlalchemy import select

from services.render.encode import probe
from services.store.db import reading
from services.store.migrate import head_revision, pending_differences
from services.store.models import ApiKey

pytestmark = pytest.mark.slow


def test_platform_commands_are_registered_in_grip() -> None:
    from services.cli import app

    commands = {c.name or c.callback.__name__ for c in app.registered_commands}
    assert {"serve", "worker", "demo", "render"} <= commands
    groups = {g.name: g.typer_instance for g in app.registered_groups}
    assert {"db", "admin", "bench"} <= set(groups)
    assert {"api", "render"} <= {c.name for c in groups["bench"].registered_commands}


def test_db_upgrade_migrates_to_the_models(stack: Stack) -> None:
    out = stack.cli("db", "upgrade").stdout
    assert out.strip() == f"database at revision {head_revision()}"
    assert pending_differences(stack.db_url) == []


def test_create_key_prints_the_key_last(stack: Stack) -> None:
    done = stack.cli("admin", "create-key", "--email", "c@clinic-a.test", "--org", "clinic-a",
                     "--role", "clinician")
    lines = done.stdout.strip().splitlines()
    assert lines[-1].startswith("grip_") and lines[-1][:12] in lines[0]
    with stack.client(lines[-1]) as c:
        assert c.get("/me")["role"] == "clinician"
        assert c.http.get("/api/v1/users").status_code == 403  # admins only
    bad = stack.cli("admin", "create-key", "--email", "not an address", check=False)
    assert bad.returncode == 2 and "'not an address' is not an email address" in bad.stderr


@needs_weights
def test_demo_uploads_follows_and_saves_the_result(stack: Stack, tmp_path: Path) -> None:
    done = stack.cli("demo", "--key", stack.key, "--out", str(tmp_path), timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "succeeded" in done.stdout and "100%" in done.stderr
    saved = list(tmp_path.glob("run-*-result.npz"))
    assert len(saved) == 1 and str(saved[0]) in done.stdout
    with np.load(io.BytesIO(saved[0].read_bytes())) as z:
        assert z["joint_quat"].shape == (600, 24, 4)
    videos = list(tmp_path.glob("run-*-preview.mp4"))
    assert len(videos) == 1 and str(videos[0]) in done.stdout
    assert probe(videos[0]).frames == 300  # the 10 s example at 30 fps
    # without a key: a temporary one in the stack's database, revoked afterwards
    again = stack.cli("demo", "--out", str(tmp_path), timeout=300)
    assert again.returncode == 0 and "new" in again.stdout  # demo@localhost's organization
    with reading(stack.db_url) as db:
        keys = db.scalars(select(ApiKey).where(ApiKey.name == "grip demo")).all()
    assert len(keys) == 1 and keys[0].revoked_at is not None


def test_demo_exits_nonzero_without_an_api(stack: Stack, tmp_path: Path) -> None:
    done = stack.cli("demo", "--api-url", f"http://127.0.0.1:{free_port()}", "--key", "grip_x",
                     "--out", str(tmp_path), check=False, timeout=120)
    assert done.returncode == 1 and "error" in done.stderr
