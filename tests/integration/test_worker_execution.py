"""What a worker does with one run, in-process on a private embedded database: transient
errors requeue (and retry with backoff, then give up), other errors fail the run readably,
cancelled runs are skipped; processing hands the run to the render stage, whose task renders
the stored result once, however often it is delivered."""

from __future__ import annotations

from collections.abc import Iterator
from datetime import timedelta
from pathlib import Path

import pytest

from services.sensors.example import standing_session
from services.sensors.format import Problem, SessionInvalid, write_session
from services.settings import get_settings
from services.store import accounts, runs, uploads
from services.store.blobs import BlobStoreUnavailable, open_blob_store
from services.store.db import dispose_all, reading, transaction
from services.store.migrate import upgrade
from services.store.models import Artifact, Run, RunFrames, RunMetrics, utcnow

queued_stages: list[tuple[int, str]] = []  # (run id, stage) handed to a stage's queue


@pytest.fixture
def run_id(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[int]:
    """A queued run of a 2 s standing session in a fresh embedded database."""
    monkeypatch.setenv("GRIP_VAR_DIR", str(tmp_path / "var"))
    for var in ("GRIP_DATABASE_URL", "GRIP_BLOB_URL", "GRIP_BROKER_URL"):
        monkeypatch.delenv(var, raising=False)
    get_settings.cache_clear()
    dispose_all()
    upgrade()
    from workers import execute

    queued_stages.clear()  # the broker is not running here: record what would be queued
    monkeypatch.setattr(execute, "enqueue_stage", lambda rid, stage, budget: queued_stages.append(
        (rid, stage)))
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
    assert report.status in ("handed off", "failed")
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


def _artifacts(run_id: int) -> list[Artifact]:
    with reading() as db:
        return list(db.query(Artifact).filter(Artifact.run_id == run_id).order_by(Artifact.id))


def test_processing_hands_off_and_the_render_task_finishes_the_run_once(run_id: int) -> None:
    from services.pipeline import stage_names, stage_start
    from services.render.encode import probe
    from workers import execute

    report = execute.execute(run_id)
    assert report.status == "handed off" and queued_stages == [(run_id, "render")]
    run = _run(run_id)
    assert (run.status, run.stage, run.worker_host) == ("running", "render", None)
    assert run.progress == pytest.approx(stage_start("render")) and "render" not in run.timings
    assert [a.name for a in _artifacts(run_id)] == ["result.npz"]
    # a redelivered processing task does not process again: it queues the render stage again
    assert execute.execute(run_id).status == "handed off"
    assert queued_stages[-1] == (run_id, "render")
    assert _run(run_id).attempt == 1

    assert execute.execute_render(run_id).status == "succeeded"
    run = _run(run_id)
    assert run.status == "succeeded" and run.progress == 1.0 and run.stage is None
    assert set(run.timings) == set(stage_names()) and run.attempt == 1
    arts = _artifacts(run_id)
    assert [(a.name, a.kind, a.content_type) for a in arts] == [
        ("result.npz", "result", "application/octet-stream"),
        ("preview.mp4", "video", "video/mp4")]
    blobs = open_blob_store()
    assert blobs.size(arts[1].blob_key) == arts[1].size_bytes
    with blobs.local_path(arts[1].blob_key, suffix=".mp4") as path:
        p = probe(path)
    assert (p.codec, p.pix_fmt, p.frames) == ("h264", "yuv420p", 60)  # the 2 s session
    with reading() as db:
        assert db.get(RunMetrics, run_id).metrics["timings_s"]["render"] > 0
    # a redelivered render task finds the run finished: nothing is rendered or added again
    assert execute.execute_render(run_id).status == "skipped"
    assert [a.id for a in _artifacts(run_id)] == [a.id for a in arts]


def test_a_render_failure_fails_the_run_readably(run_id: int,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    from services import pipeline
    from workers import execute

    def broken(arrays, video, on_progress=None, cancelled=None):  # noqa: ANN001, ANN202
        on_progress("render", 0.85)
        raise RuntimeError("no EGL display")

    assert execute.execute(run_id).status == "handed off"
    monkeypatch.setattr(pipeline, "render_result", broken)
    assert execute.execute_render(run_id).status == "failed"
    run = _run(run_id)
    assert run.status == "failed" and run.finished_at is not None
    assert run.error == "processing failed in stage render: RuntimeError: no EGL display"
    assert "kinematics" in run.timings  # the earlier stages' timings are kept


def test_a_run_cancelled_while_waiting_to_render_leaves_nothing(run_id: int) -> None:
    from workers import execute

    assert execute.execute(run_id).status == "handed off"
    with transaction() as db:
        assert runs.cancel(db, db.get(Run, run_id))
    assert execute.execute_render(run_id).status == "skipped"
    assert _artifacts(run_id) == []
    with reading() as db:
        assert db.query(RunFrames).filter(RunFrames.run_id == run_id).count() == 0
        assert db.get(RunMetrics, run_id) is None
    assert open_blob_store().keys(f"orgs/{_run(run_id).organization_id}/runs/{run_id}/") == []
    assert _run(run_id).status == "cancelled"


def test_the_watchdog_hands_a_silent_render_back_to_its_queue(run_id: int) -> None:
    from workers import execute

    assert execute.execute(run_id).status == "handed off"
    now = utcnow()
    with transaction() as db:  # waiting for a render worker, long silent: left to its deadline
        db.get(Run, run_id).heartbeat_at = now - timedelta(seconds=600)
        swept = runs.sweep(db, heartbeat_timeout_s=30, max_attempts=3, now=now,
                           handed_off_stages=("render",))
        assert (swept.requeue, swept.handed_off, swept.failed) == ([], [], [])
    with transaction() as db:  # a render worker took it, then went silent
        got = runs.claim(db, run_id, "render-host:1", 30, stage="render")
        assert isinstance(got, runs.Claim) and got.attempt == 1
        db.get(Run, run_id).heartbeat_at = now - timedelta(seconds=60)
    with transaction() as db:
        swept = runs.sweep(db, heartbeat_timeout_s=30, max_attempts=3, now=now,
                           handed_off_stages=("render",))
        assert swept.handed_off == [(run_id, "render")] and swept.requeue == []
        run = db.get(Run, run_id)
        assert (run.status, run.stage, run.worker_host, run.attempt) == (
            "running", "render", None, 2)
        assert "went silent in stage render" in run.error
    with transaction() as db:  # the silent worker's writes are refused now
        assert not runs.heartbeat(db, got, "render", 0.9)
    assert execute.execute_render(run_id).status == "succeeded"
    assert _run(run_id).attempt == 2
