"""Shared fixtures: small synthetic datasets made once per test session."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def synth_dir(tmp_path_factory) -> Path:
    """Four noisy 6 s synthetic sessions with truth (seed 123)."""
    from services.sensors.dataset import synthesize

    out = tmp_path_factory.mktemp("synth")
    synthesize(out, sequences=4, seconds=6.0, seed=123, noise=True, workers=1)
    return out
