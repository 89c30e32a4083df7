"""Cancelling runs, a worker process killed with SIGKILL mid-run (redelivered, no duplicated
frames), a whole worker lost (the watchdog requeues), and the watchdog's deadlines."""

from __future__ import annotations

import math
import os
import signal
import time
from collections.abc import Callable
from datetime import timedelta

import pytest
from platform_stack import Processed, Stack, needs_weights, pid_of, ppid

from services.store import runs
from services.store.db import reading, transaction
from services.store.frames import CHUNK_FRAMES
from services.store.models import Run, RunFrames, RunStatus, utcnow

pytestmark = [pytest.mark.slow, needs_weights]
POLL_S = 0.005


def _poll(c, run_id: int, until: Callable[[dict], bool], timeout: float = 60.0) -> dict:  # noqa: ANN001
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        run = c.get(f"/runs/{run_id}")
        if until(run):
            return run
        time.sleep(POLL_S)
    raise AssertionError(f"run {run_id} never reached the state; last {run}")


def _run_row_free(stack: Stack, run_id: int) -> bool:
    """True when no open transaction holds the run's row (SQLite: the write lock), so that a
    worker stopped now does not block the API's writes until it is continued."""
    if stack.mode == "embedded":
        import sqlite3

        conn = sqlite3.connect(stack.db_url.removeprefix("sqlite:///"), timeout=0.3,
                               isolation_level=None)
        try:
            conn.execute("BEGIN IMMEDIATE")
            conn.execute("ROLLBACK")
            return True
        except sqlite3.OperationalError:
            return False
        finally:
            conn.close()
    import psycopg

    with psycopg.connect(stack.db_url) as conn:
        conn.execute("SET lock_timeout = '300ms'")
        try:
            conn.execute("SELECT id FROM runs WHERE id = %s FOR UPDATE", (run_id,))
            return True
        except psycopg.errors.LockNotAvailable:
            return False
        finally:
            conn.rollback()


def _frozen_mid_run(stack: Stack, c, session_id: int, tries: int = 6) -> tuple[dict, int]:  # noqa: ANN001
    """A new run of the session, its worker process stopped (SIGSTOP) while it is running,
    outside a database write. Runs of a 10 s session are short, so a try that finished
    before the stop is repeated."""
    for _ in range(tries):
        run = c.post(f"/sessions/{session_id}/runs")
        run = _poll(c, run["id"], lambda r: r["status"] != "queued")
        if run["status"] != "running":
            continue
        host = stack.worker_host(run["id"])
        if host is None:  # handed off to the render queue, between two workers
            continue
        pid = pid_of(host)
        for _ in range(20):  # stopped inside a write transaction: let it finish, stop again
            os.kill(pid, signal.SIGSTOP)
            if _run_row_free(stack, run["id"]):
                break
            os.kill(pid, signal.SIGCONT)
            time.sleep(0.02)
        else:
            os.kill(pid, signal.SIGCONT)
            continue
        run = c.get(f"/runs/{run['id']}")
        if run["status"] == "running":
            return run, pid
        os.kill(pid, signal.SIGCONT)
    raise AssertionError(f"no run was caught running in {tries} tries")


def _frames(stack: Stack, run_id: int) -> list[RunFrames]:
    with reading(stack.db_url) as db:
        return db.query(RunFrames).filter(RunFrames.run_id == run_id).all()


def test_cancel_a_queued_run(stack: Stack, processed: Processed) -> None:
    worker_main = ppid(pid_of(stack.worker_host(processed.run["id"])))
    with stack.client() as c:
        os.kill(worker_main, signal.SIGSTOP)  # the worker takes nothing from the queue now
        try:
            run = c.post(f"/sessions/{processed.session['id']}/runs")
            assert run["status"] == "queued"
            cancelled = c.post(f"/runs/{run['id']}/cancel")
            assert cancelled["status"] == "cancelled" and cancelled["finished_at"]
        finally:
            os.kill(worker_main, signal.SIGCONT)
        follow = c.post(f"/sessions/{processed.session['id']}/runs")  # processed after it
        assert c.wait(follow["id"], timeout=120)["status"] == "succeeded"
        final = c.get(f"/runs/{run['id']}")
        assert final["status"] == "cancelled" and final["attempt"] == 0
        again = c.http.post(f"/api/v1/runs/{run['id']}/cancel")
        assert again.status_code == 409 and "cancelled" in again.json()["detail"]
        assert c.http.get(f"/api/v1/runs/{run['id']}/frames").status_code == 409
        events = list(c.events(run["id"]))
        assert events[-1][0] == "end" and events[-1][1]["status"] == "cancelled"


def test_cancel_a_running_run(stack: Stack, processed: Processed) -> None:
    with stack.client() as c:
        run, pid = _frozen_mid_run(stack, c, processed.session["id"])
        try:
            assert c.post(f"/runs/{run['id']}/cancel")["status"] == "cancelled"
        finally:
            os.kill(pid, signal.SIGCONT)
        time.sleep(1.0)  # the worker goes on until its next stage boundary, then stops
        final = c.get(f"/runs/{run['id']}")
        assert final["status"] == "cancelled" and final["error"] == "cancelled by the user"
        assert _frames(stack, run["id"]) == []
        assert c.get(f"/runs/{run['id']}/artifacts") == []


def test_sigkilled_worker_process_is_redelivered_without_duplicates(
        stack: Stack, processed: Processed) -> None:
    with stack.client() as c:
        run, pid = _frozen_mid_run(stack, c, processed.session["id"])
        host = stack.worker_host(run["id"])
        os.kill(pid, signal.SIGKILL)
        final = c.wait(run["id"], timeout=120)
        assert final["status"] == "succeeded", (final, stack.log_tail())
        assert final["attempt"] == 2 and stack.worker_host(run["id"]) != host
        rows = c.get(f"/runs/{run['id']}/frames", start=0, stop=600)
        assert len(rows["fields"]["root_pos"]) == 600
    chunks = _frames(stack, run["id"])
    assert sorted(ch.chunk_index for ch in chunks) == list(range(math.ceil(600 / CHUNK_FRAMES)))
    assert sum(ch.num_frames for ch in chunks) == 600


def test_worker_killed_while_rendering_is_redelivered_once(stack: Stack,
                                                           processed: Processed) -> None:
    """SIGKILL the worker process in the render stage: the render task is redelivered, the
    new pool process takes the run over and finishes it with one video, no duplicates."""
    with stack.client() as c:
        for _ in range(4):
            run = c.post(f"/sessions/{processed.session['id']}/runs")
            run = _poll(c, run["id"], lambda r: r["status"] not in ("queued", "running") or (
                r["stage"] == "render" and stack.worker_host(r["id"]) is not None),
                timeout=120)
            if run["status"] == "running":
                break
        else:
            raise AssertionError("no run was caught rendering")
        host = stack.worker_host(run["id"])
        os.kill(pid_of(host), signal.SIGKILL)
        final = c.wait(run["id"], timeout=120)
        assert final["status"] == "succeeded", (final, stack.log_tail())
        assert final["attempt"] == 2 and stack.worker_host(run["id"]) != host
        arts = c.get(f"/runs/{run['id']}/artifacts")
        assert sorted(a["name"] for a in arts) == ["preview.mp4", "result.npz"]
        video = c.http.get(f"/api/v1/runs/{run['id']}/artifacts/preview.mp4")
        assert video.status_code == 200 and len(video.content) == arts[1]["size_bytes"]
    assert sum(ch.num_frames for ch in _frames(stack, run["id"])) == 600


def test_lost_worker_is_detected_by_the_watchdog(stack: Stack, processed: Processed) -> None:
    """The whole worker (main process and its pool) dies; a new worker's watchdog finds the
    run silent, queues it again, and the new worker finishes it."""
    with stack.client() as c:
        run, child = _frozen_mid_run(stack, c, processed.session["id"])
        main = ppid(child)
        os.kill(main, signal.SIGKILL)
        os.kill(child, signal.SIGKILL)
        stack.start_worker()
        final = c.wait(run["id"], timeout=150)
        assert final["status"] == "succeeded", (final, stack.log_tail())
        assert final["attempt"] == 2
    assert sum(ch.num_frames for ch in _frames(stack, run["id"])) == 600


def test_watchdog_sweep_fails_overdue_runs_readably(stack: Stack, processed: Processed) -> None:
    """The sweep on this stack's database: an overdue queued run fails with a reason, a silent
    running run is queued again, and one silent on its last attempt fails."""
    now = utcnow()
    # one transaction: the stack's own watchdog (every 2 s) never sees these rows uncommitted,
    # so only this sweep acts on them
    with transaction(stack.db_url) as db:
        session = db.get(runs.SessionRecord, processed.session["id"])
        made = [runs.new_run(db, session, "test", budget=60, queue_allowance_s=0)
                for _ in range(3)]
        overdue, silent, exhausted = made
        overdue.deadline_at = now - timedelta(seconds=1)
        for r, attempt in ((silent, 1), (exhausted, 3)):
            r.status, r.attempt, r.stage, r.progress = RunStatus.running.value, attempt, \
                "kinematics", 0.5
            r.heartbeat_at, r.deadline_at = now - timedelta(seconds=60), now + timedelta(hours=1)
            r.worker_host = "elsewhere:1"
        db.flush()
        ids = [r.id for r in made]
        swept = runs.sweep(db, heartbeat_timeout_s=30, max_attempts=3, now=now)
        assert [rid for rid, _ in swept.requeue] == [ids[1]]
        assert sorted(swept.failed) == [ids[0], ids[2]]
        got = {r.id: r for r in db.query(Run).filter(Run.id.in_(ids))}
        assert "did not finish by its deadline" in got[ids[0]].error
        assert "re-process the session" in got[ids[0]].error
        assert got[ids[1]].status == "queued" and "went silent in stage kinematics at 50%" \
            in got[ids[1]].error
        assert got[ids[2]].status == "failed" and "on each of 3 attempts" in got[ids[2]].error
        for r in got.values():  # leave nothing for the stack's own watchdog to act on
            r.status = RunStatus.cancelled.value
