"""`grip serve --with-worker` (what `make run` starts) on a fresh directory: prints the URL and
a first API key, serves, and leaves no process behind when stopped."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import httpx
import pytest
from platform_stack import CLI, ROOT, stack_env

from workers.embedded_broker import is_up, socket_path

pytestmark = pytest.mark.slow


def _children(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True,
                         text=True).stdout
    return [int(x) for x in out.split()]


def test_fresh_embedded_stack_prints_url_and_first_key_and_stops_cleanly(
        tmp_path: Path) -> None:
    env = stack_env(tmp_path, {})
    proc = subprocess.Popen([*CLI, "serve", "--with-worker"], env=env, cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        lines = [proc.stdout.readline().strip() for _ in range(3)]
        assert lines[0].startswith(f"GRIP API on {env['GRIP_API_URL']}"), lines
        key = lines[2]
        assert key.startswith("grip_")
        deadline, r = time.monotonic() + 60, None
        while time.monotonic() < deadline:
            try:
                r = httpx.get(env["GRIP_API_URL"] + "/api/v1/me",
                              headers={"Authorization": f"Bearer {key}"}, timeout=2)
                break
            except httpx.TransportError:
                time.sleep(0.2)
        assert r is not None and r.status_code == 200
        assert r.json()["email"] == "admin@localhost"
        assert is_up(socket_path(tmp_path / "var"))
        workers = _children(proc.pid)
        assert workers  # the worker (and the broker) run beside the API
        worker = [p for p in workers if b" worker" in Path(f"/proc/{p}/cmdline").read_bytes()
                  .replace(b"\0", b" ")]
        assert len(worker) == 1, workers
        # a run takes the CPU the API leaves (GRIP_EMBEDDED_WORKER_NICE, 10 steps lower)
        api_nice = os.getpriority(os.PRIO_PROCESS, proc.pid)
        assert os.getpriority(os.PRIO_PROCESS, worker[0]) == min(19, api_nice + 10)
        group = Path(f"/proc/{worker[0]}/autogroup")  # its session's group, where there are
        if group.exists() and Path("/proc/sys/kernel/sched_autogroup_enabled").read_text() \
                .strip() == "1":
            assert group.read_text().split()[-1] == "10"
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=60) == 0
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and any(_alive(p) for p in workers):
        time.sleep(0.2)
    assert not any(_alive(p) for p in workers)
    assert not is_up(socket_path(tmp_path / "var"))


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f"/proc/{pid}/stat")
    return stat.exists() and stat.read_text().rsplit(")", 1)[1].split()[0] != "Z"
