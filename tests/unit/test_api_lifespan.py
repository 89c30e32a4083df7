"""The API process keeps its start-up heap out of the garbage collector (no full-heap pauses)."""

from __future__ import annotations

import gc

from fastapi.testclient import TestClient

from api.main import create_app


def test_startup_freezes_the_heap_and_shutdown_releases_it() -> None:
    before = gc.get_freeze_count()
    with TestClient(create_app()) as client:
        assert gc.get_freeze_count() > before + 10_000  # torch, numpy, SQLAlchemy, …
        assert client.get("/healthz").status_code == 200
    assert gc.get_freeze_count() == 0
