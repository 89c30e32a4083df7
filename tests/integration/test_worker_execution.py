"""What a worker does with one run, in-process on a private embedded database: transient
errors requeue (and retry with backoff, then give up), other errors fail the run readably,
cancelled runs are skipped."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from services.sensors.example import standing_session
from services.sensors.format import Problem, SessionInvalid, write_session
from services.settings import get_settings
from services.store import accounts, runs, uploads
from services.store.blobs import BlobStoreUnavailable, open_blob_store
from services.store.db import dispose_all, reading, transaction
from services.store.migrate import upgrade
from services.store.models import Run


@pytest.fixture
def run_id(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[int]:
    """A queued run of a 2 s standing session in a fresh embedded database."""
    monkeypatch.setenv("GRIP_VAR_DIR", str(tmp_path / "var"))
    for var in ("GRIP_DATABASE_URL", "GRIP_BLOB_URL", "GRIP_BROKER_URL"):
        monkeypatch.delenv(var, raising=False)
    get_settings.cache_clear()
    dispose_all()
    upgrade()
    with transaction() as db:
        user = accounts.get_or_create_user(db, "w@x.test", "worker-tests")
        org, uid = user.organization_id, user.id
    path = write_session(standing_session(2.0), tmp_path / "s.npz")
    with open(path, "rb") as f:
        spooled = uploads.spool(f, tmp_path / "spooled.npz", "s.npz", 10**7)
    got = uploads.ingest(
        spooled, organization_id=org, user_id=uid, metadata=uploads.UploadMetadata(),
        blobs=open_blob_store(), enqueue=lambda run: None,
        make_run=lambda db, rec: runs.new_run(db, rec, "test", budget=60,
                                              queue_allowance_s=3600))
    yield got.run.id
    dispose_all()
    get_settings.cache_clear()


def _run(run_id: int) -> Run:
    with reading() as db:
        return db.get(Run, run_id)


class _Unreachable:
    def local_path(self, key: str, suffix: str = ""):  # noqa: ANN201
        raise BlobStoreUnavailable("S3 get_object: connection refused")


def test_transient_error_requeues_and_retries_until_it_gives_up(
        run_id: int, monkeypatch: pytest.MonkeyPatch) -> None:
    from workers import execute, tasks

    monkeypatch.setattr(execute, "open_blob_store", lambda: _Unreachable())
    with pytest.raises(execute.TransientFailure):
        execute.execute(run_id)
    run = _run(run_id)
    assert run.status == "queued" and run.attempt == 1 and "transient" in run.error
    # the task: retried (eagerly here) task_retries times, then the run fails readably
    result = tasks.process_run.apply(args=[run_id])
    assert result.get() == "failed"
    run = _run(run_id)
    assert run.status == "failed" and run.attempt == 1 + 1 + get_settings().task_retries
    assert run.error.startswith("gave up after repeated transient errors")
    assert "connection refused" in run.error


def test_backoff_grows_exponentially() -> None:
    from workers.tasks import backoff_s

    base = get_settings().retry_backoff_s
    for n in range(4):
        assert 0.8 * base * 2**n <= backoff_s(n) <= 1.2 * base * 2**n


def test_unexpected_error_fails_the_run_with_the_stage(run_id: int,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    from services import pipeline
    from workers import execute

    def broken(path, on_progress=None, cancelled=None):  # noqa: ANN001, ANN202
        on_progress("kinematics", 0.5)
        raise RuntimeError("boom")

    monkeypatch.setattr(pipeline, "process", broken)
    report = execute.execute(run_id)
    assert report.status == "failed"
    run = _run(run_id)
    assert run.status == "failed" and run.finished_at is not None
    assert run.error == "processing failed in stage kinematics: RuntimeError: boom"


def test_invalid_session_fails_with_its_problems(run_id: int,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    from services import pipeline
    from workers import execute

    def invalid(path, on_progress=None, cancelled=None):  # noqa: ANN001, ANN202
        raise SessionInvalid([Problem(field="imu_acc", problem="12 non-finite samples")])

    monkeypatch.setattr(pipeline, "process", invalid)
    assert execute.execute(run_id).status == "failed"
    assert _run(run_id).error == ("the session cannot be processed: imu_acc: "
                                  "12 non-finite samples")


def test_cancelled_and_finished_runs_are_skipped(run_id: int) -> None:
    from workers import execute

    with transaction() as db:
        assert runs.cancel(db, db.get(Run, run_id))
    assert execute.execute(run_id).status == "skipped"
    assert _run(run_id).attempt == 0
    assert execute.execute(10**6).status == "skipped"  # gone


def test_a_run_held_by_a_live_worker_is_left_alone(run_id: int,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    from workers import execute

    monkeypatch.setenv("GRIP_HEARTBEAT_TIMEOUT_S", "0.5")
    monkeypatch.setenv("GRIP_HEARTBEAT_S", "0.1")
    get_settings.cache_clear()
    with transaction() as db:
        claim = runs.claim(db, run_id, "another-host:1", heartbeat_timeout_s=30)
    assert isinstance(claim, runs.Claim)
    with transaction() as db:  # its heartbeat is fresh: busy
        assert isinstance(runs.claim(db, run_id, "here:2", 30), runs.Busy)
    report = execute.execute(run_id)  # waits out the timeout, then takes the run over
    assert report.status in ("succeeded", "failed")
    assert _run(run_id).attempt == 2


def test_a_run_that_keeps_killing_its_worker_fails_instead_of_looping(run_id: int) -> None:
    from workers import execute

    with transaction() as db:
        run = db.get(Run, run_id)
        run.status, run.attempt, run.stage, run.progress = "running", 3, "dynamics", 0.4
        run.worker_host = f"{runs.worker_identity().rpartition(':')[0]}:{2**22 + 7}"  # dead
    assert execute.execute(run_id).status == "skipped"
    run = _run(run_id)
    assert run.status == "failed" and run.attempt == 3
    assert "lost in stage dynamics at 40% on each of 3 attempts" in run.error
