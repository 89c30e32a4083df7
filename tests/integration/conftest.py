"""Fixtures of the integration suite: each stack-using test runs against production mode
(PostgreSQL, Redis) and embedded mode (SQLite, the app's own broker), with real API and
worker processes."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from platform_stack import (
    MISSING_WEIGHTS,
    WEIGHTS_DIR,
    Processed,
    Stack,
    embedded,
    production,
    running,
)


@pytest.fixture(scope="session", params=["production", "embedded"])
def stack(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
          ) -> Iterator[Stack]:
    base = tmp_path_factory.mktemp(f"stack-{request.param}")
    with running(production(base) if request.param == "production" else embedded(base)) as s:
        yield s


@pytest.fixture(scope="session")
def session_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 10 s synthetic walking session (procedural motion through the virtual sensors)."""
    from services.sensors.dataset import synthesize

    out = tmp_path_factory.mktemp("walk")
    return synthesize(out, sequences=1, seconds=10.0, seed=11, workers=1, progress=False)[0]


@pytest.fixture(scope="session")
def processed(stack: Stack, session_file: Path) -> Processed:
    if MISSING_WEIGHTS:
        pytest.skip(f"no {', '.join(MISSING_WEIGHTS)} in {WEIGHTS_DIR}")
    with stack.client() as c:
        code, body = c.upload(session_file, {"subject_code": "P-001",
                                             "recorded_at": "2026-03-01T09:30:00Z",
                                             "notes": "integration"})
        assert code == 201, body
        events: list[tuple[str, dict]] = []
        final = c.wait(body["run"]["id"], timeout=180,
                       on_event=lambda name, run: events.append((name, run)))
        assert final["status"] == "succeeded", (final, stack.log_tail())
        return Processed(body["session"], final, events)
