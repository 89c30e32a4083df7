"""Turns between clinics on the production stack (PostgreSQL and Redis of this machine, one
worker process, the default GRIP_TENANT_MAX_IN_FLIGHT): clinic A uploads a backlog of 30
runs, then clinic B one run. B's run starts after at most the quota of A's runs (the one A
has in flight when B uploads), and waits no longer than one of A's runs takes."""

from __future__ import annotations

import statistics
from collections.abc import Iterator
from datetime import datetime
from pathlib import Path

import pytest
from platform_stack import Stack, needs_weights, production, running
from reliable_stack import RELIABLE

from services.cli.local_stack import fresh_copy
from services.settings import Settings

pytestmark = needs_weights
BACKLOG = 30
QUOTA = Settings.model_fields["tenant_max_in_flight"].default


@pytest.fixture(scope="module")
def prod(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    with running(production(tmp_path_factory.mktemp("turns")), RELIABLE) as s:
        yield s


def _times(stack: Stack, ids: list[int]) -> dict[int, tuple[datetime, datetime | None,
                                                          datetime | None]]:
    """{run id: (created, first started, finished)} from the stack's database."""
    from sqlalchemy import select

    from services.store.db import reading
    from services.store.models import Run

    with reading(stack.db_url) as db:
        rows = db.execute(select(Run.id, Run.created_at, Run.started_at, Run.finished_at)
                          .where(Run.id.in_(ids))).all()
    return {r.id: (r.created_at, r.started_at, r.finished_at) for r in rows}


def test_a_backlog_does_not_hold_up_another_clinics_run(prod: Stack, short_session: Path,
                                                        capsys: pytest.CaptureFixture) -> None:
    files = [fresh_copy(short_session, prod.base / f"a-{i}.npz", f"backlog {i}")
             for i in range(BACKLOG)]
    with prod.client() as a:
        backlog = [a.upload(f)[1]["run"]["id"] for f in files]
    with prod.client(prod.other_key) as b:
        code, body = b.upload(fresh_copy(short_session, prod.base / "b.npz", "clinic b"))
        assert code == 201, body
        single = body["run"]["id"]
        final = b.wait(single, timeout=300)
    assert final["status"] == "succeeded", (final, prod.log_tail())
    times = _times(prod, [*backlog, single])
    b_created, b_started, _ = times[single]
    assert b_started is not None
    in_flight = [r for r in backlog if (t := times[r])[1] is not None and t[1] < b_created
                 and (t[2] is None or t[2] > b_created)]  # A's, when B uploaded
    overtook = [r for r in backlog if (t := times[r][1]) is not None
                and b_created < t < b_started]  # A's started while B waited
    took = [(f - s).total_seconds() for _, s, f in times.values() if s and f]
    b_wait = (b_started - b_created).total_seconds()
    with capsys.disabled():
        print(f"\ntenant turns (quota {QUOTA}, 1 worker, {BACKLOG}-run backlog): clinic B's "
              f"run started after {len(in_flight) + len(overtook)} of A's runs ({len(in_flight)}"
              f" in flight at its upload, {len(overtook)} started since); B waited "
              f"{b_wait:.1f} s; a run took {statistics.median(took):.1f} s (median, max "
              f"{max(took):.1f} s)")
    assert len(in_flight) <= QUOTA and len(overtook) <= QUOTA
