"""A stalled broker (its Redis stopped with SIGSTOP) does not wedge the API: /healthz stays
fast, /readyz says not ready within 2 s and never ties up request threads, uploads answer
within 2 s, and their runs are delivered once the broker answers again."""

from __future__ import annotations

import os
import signal
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import pytest
from platform_stack import Stack, needs_weights
from reliable_stack import broker_pid, wait_for

from services.cli.local_stack import fresh_copy

READYZ_FLOOD = 45  # more than the API's thread pool has threads


def _timed_get(client: httpx.Client, path: str) -> tuple[int, float]:
    start = time.perf_counter()
    r = client.get(path)
    return r.status_code, time.perf_counter() - start


@pytest.fixture
def stalled(stack: Stack):  # noqa: ANN201
    pid = broker_pid(stack)
    os.kill(pid, signal.SIGSTOP)
    stopped_at = time.monotonic()
    try:
        yield stopped_at
    finally:
        os.kill(pid, signal.SIGCONT)


@needs_weights
def test_broker_stall(stack: Stack, stalled: float, short_session: Path, tmp_path: Path
                      ) -> None:
    auth = {"Authorization": f"Bearer {stack.key}"}
    first_file = fresh_copy(short_session, tmp_path / "first.npz", "stall 1")

    def upload_now() -> tuple[httpx.Response, float]:  # before readiness notices the stall
        with httpx.Client(base_url=stack.url, headers=auth, timeout=10) as c, \
                open(first_file, "rb") as f:
            start = time.perf_counter()
            r = c.post("/api/v1/sessions", files={"file": ("first.npz", f)})
            return r, time.perf_counter() - start

    with ThreadPoolExecutor(1) as pool:
        uploading = pool.submit(upload_now)
        not_ready = wait_for("/readyz to say not ready", lambda: (
            (r := httpx.get(stack.url + "/readyz", timeout=5)).status_code == 503
            and r.json()), timeout=10)
        ready_after = time.monotonic() - stalled
        first, first_s = uploading.result()
    assert not_ready["broker"].startswith("unavailable")
    limits = httpx.Limits(max_connections=READYZ_FLOOD + 10)
    with httpx.Client(base_url=stack.url, headers=auth, timeout=10, limits=limits) as c, \
            ThreadPoolExecutor(READYZ_FLOOD) as pool:
        flooding = [pool.submit(_timed_get, c, "/readyz") for _ in range(READYZ_FLOOD)]
        health = [_timed_get(c, "/healthz") for _ in range(20)]  # during the flood
        reads = [_timed_get(c, "/api/v1/sessions") for _ in range(5)]
        flood = [f.result() for f in flooding]
        start = time.perf_counter()
        with open(fresh_copy(short_session, tmp_path / "s.npz", "stall"), "rb") as f:
            up = c.post("/api/v1/sessions", files={"file": ("s.npz", f)})
        upload_s = time.perf_counter() - start
    print(f"broker stalled: /readyz 503 after {ready_after:.2f} s; flood of {READYZ_FLOOD} "
          f"max {max(t for _, t in flood) * 1000:.0f} ms; /healthz max "
          f"{max(t for _, t in health) * 1000:.1f} ms; GET /sessions max "
          f"{max(t for _, t in reads) * 1000:.0f} ms; uploads {first.status_code} in "
          f"{first_s:.2f} s (as it stalled), {up.status_code} in {upload_s:.2f} s")
    assert ready_after < 2.0
    assert {code for code, _ in flood} == {503} and max(t for _, t in flood) < 2.0
    assert {code for code, _ in health} == {200} and max(t for _, t in health) < 0.1
    assert {code for code, _ in reads} == {200} and max(t for _, t in reads) < 1.0
    assert first.status_code == 201 and first_s < 2.0, first.text
    assert up.status_code == 201 and upload_s < 2.0, up.text
    queued = [r.json()["run"] for r in (first, up)]
    assert [r["status"] for r in queued] == ["queued", "queued"]
    os.kill(broker_pid(stack), signal.SIGCONT)  # the broker is back: the runs are delivered
    with stack.client() as c:
        finals = [c.wait(r["id"], timeout=120) for r in queued]
    assert [(f["status"], f["attempt"]) for f in finals] == [("succeeded", 1)] * 2, finals
    wait_for("ready again", lambda: httpx.get(stack.url + "/readyz", timeout=5)
             .status_code == 200, timeout=30)
