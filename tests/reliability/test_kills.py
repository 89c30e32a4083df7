"""kill -9 at the worst moments: the API between a run's commit and its publish (the fault
point GRIP_FAULT_POINT=after_commit), the worker's parent and its pool process mid-run. No
run is lost or processed twice, no process is orphaned, and readiness follows the worker."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import httpx
import pytest
from platform_stack import CLI, ROOT, Stack, free_port, needs_weights, pid_of
from reliable_stack import (
    in_group,
    run_row,
    wait_for,
    worker_pid,
)

from services.cli.local_stack import fresh_copy

pytestmark = needs_weights


def _api(stack: Stack, port: int, **env: str) -> subprocess.Popen[bytes]:
    log = open(stack.base / f"api-{port}.log", "ab")  # noqa: SIM115 (the process keeps it)
    proc = subprocess.Popen([*CLI, "serve", "--port", str(port)], cwd=ROOT,
                            env={**stack.env, **env}, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)
    url = f"http://127.0.0.1:{port}/healthz"
    wait_for("the second API", lambda: proc.poll() is not None or _up(url), timeout=90)
    assert proc.poll() is None, stack.log_tail()
    return proc


def _up(url: str) -> bool:
    try:
        return httpx.get(url, timeout=1).status_code == 200
    except httpx.TransportError:
        return False


def _running(stack: Stack, run_id: int) -> dict | None:
    row = run_row(stack, run_id)
    return row if row["status"] == "running" and row["worker_host"] else None


def test_api_killed_between_commit_and_publish(stack: Stack, short_session: Path,
                                               tmp_path: Path) -> None:
    port = free_port()
    faulty = _api(stack, port, GRIP_FAULT_POINT="after_commit")
    session = fresh_copy(short_session, tmp_path / "k.npz", "kill after commit")
    with httpx.Client(base_url=f"http://127.0.0.1:{port}",
                      headers={"Authorization": f"Bearer {stack.key}"}, timeout=30) as c, \
            open(session, "rb") as f, pytest.raises(httpx.TransportError):
        c.post("/api/v1/sessions", files={"file": ("k.npz", f)})
    killed_at = time.monotonic()
    assert faulty.wait(timeout=10) == -signal.SIGKILL
    assert any(n.startswith(f"upload-{faulty.pid}-") for n in stack.tmp_files())
    with stack.client() as c:
        code, again = c.upload(session)  # the same bytes: the committed session and run
        assert code == 200 and again["run"]["status"] in ("queued", "running", "succeeded")
        final = c.wait(again["run"]["id"], timeout=120)
    recovered_s = time.monotonic() - killed_at
    print(f"API killed after commit: run delivered and succeeded {recovered_s:.1f} s later")
    assert final["status"] == "succeeded" and final["attempt"] == 1, final
    assert run_row(stack, final["id"])["published_at"] is not None
    restarted = _api(stack, port)  # an API starting removes the dead one's spooled upload
    try:
        assert not [n for n in stack.tmp_files() if n.startswith(f"upload-{faulty.pid}-")]
    finally:
        restarted.send_signal(signal.SIGTERM)
        restarted.wait(timeout=30)


def test_worker_parent_killed_mid_run(stack: Stack, short_session: Path, tmp_path: Path
                                      ) -> None:
    parent = worker_pid(stack)
    with stack.client() as c:
        code, up = c.upload(fresh_copy(short_session, tmp_path / "w.npz", "kill parent"))
        assert code == 201
        run_id = up["run"]["id"]
        wait_for("the run to start", lambda: _running(stack, run_id), timeout=60)
        group = in_group(parent)
        assert len(group) >= 3  # parent, pool process, beat
        os.kill(parent, signal.SIGKILL)
        killed_at = time.monotonic()
        wait_for("the old worker's group to be gone", lambda: not in_group(parent), timeout=10)
        final = c.wait(run_id, timeout=120)
    recovered_s = time.monotonic() - killed_at
    new_parent = worker_pid(stack)
    print(f"worker parent killed: {len(group)} processes of its group reaped, a new worker "
          f"(pid {new_parent}), the run succeeded {recovered_s:.1f} s later")
    assert new_parent != parent
    assert final["status"] == "succeeded" and final["attempt"] == 2, final


def test_pool_process_killed_mid_run(stack: Stack, short_session: Path, tmp_path: Path
                                     ) -> None:
    with stack.client() as c:
        code, up = c.upload(fresh_copy(short_session, tmp_path / "p.npz", "kill child"))
        assert code == 201
        row = wait_for("the run to start", lambda: _running(stack, up["run"]["id"]),
                       timeout=60)
        os.kill(pid_of(row["worker_host"]), signal.SIGKILL)
        killed_at = time.monotonic()
        final = c.wait(up["run"]["id"], timeout=120)
    print(f"pool process killed: the run succeeded {time.monotonic() - killed_at:.1f} s later")
    assert final["status"] == "succeeded" and final["attempt"] == 2, final


def test_readiness_follows_the_worker_heartbeat(stack: Stack) -> None:
    parent = worker_pid(stack)
    os.kill(parent, signal.SIGSTOP)  # alive but silent: its heartbeat expires
    try:
        body = wait_for("not ready without a worker", lambda: (
            (r := httpx.get(stack.url + "/readyz", timeout=5)).status_code == 503
            and r.json()), timeout=15)
        assert body["worker"].startswith("unavailable") and body["broker"] == "ok"
    finally:
        os.kill(parent, signal.SIGCONT)
    wait_for("ready again", lambda: httpx.get(stack.url + "/readyz", timeout=5)
             .status_code == 200, timeout=15)
