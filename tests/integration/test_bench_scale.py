"""`grip bench scale` on this machine's PostgreSQL and Redis: the runs it uploads are each
processed exactly once, and it leaves neither its schema nor its queues behind."""

from __future__ import annotations

from pathlib import Path

import psycopg
import pytest
import redis
from platform_stack import PG_ADMIN, REDIS, needs_weights

from services.cli.bench_scale import bench


@needs_weights
@pytest.mark.slow
def test_two_sessions_on_two_workers_are_each_processed_once(tmp_path: Path) -> None:
    with psycopg.connect(PG_ADMIN) as conn:
        before = {r[0] for r in conn.execute("SELECT nspname FROM pg_namespace")}
    r = bench([2], 2, tmp_path, PG_ADMIN, REDIS, timeout_s=600)
    (row,) = r["rows"]
    assert row["processed"] == 2 and row["failed"] == 0
    assert row["claimed_more_than_once"] == 0
    assert row["worker_processes_used"] in (1, 2)
    assert row["sessions_per_min"] == pytest.approx(120.0 / row["makespan_s"], rel=0.01)
    with psycopg.connect(PG_ADMIN) as conn:
        after = {r[0] for r in conn.execute("SELECT nspname FROM pg_namespace")}
    assert not {s for s in after - before if s.startswith("grip_bench_")}
    assert not redis.Redis.from_url(REDIS).keys("*grip-bench-*")


def test_bad_counts_are_named(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="whole numbers"):
        bench([0], 1, tmp_path, PG_ADMIN, REDIS)
