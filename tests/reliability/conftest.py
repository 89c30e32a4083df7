"""Fixtures of the reliability suite: one embedded stack (`grip serve --with-worker`: API,
supervised worker, the app's own broker) with short intervals, and a short session file."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "integration"))
from platform_stack import Stack, embedded, running  # noqa: E402
from reliable_stack import RELIABLE  # noqa: E402


@pytest.fixture(scope="session")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    with running(embedded(tmp_path_factory.mktemp("reliability")), RELIABLE) as s:
        yield s


@pytest.fixture(scope="session")
def short_session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 3 s synthetic walking session."""
    from services.sensors.dataset import synthesize

    out = tmp_path_factory.mktemp("short")
    return synthesize(out, sequences=1, seconds=3.0, seed=5, workers=1, progress=False)[0]
